"""The batched world and law: one robot is the scalar world and servo, exactly; the fast
mode's means are the full model's; rooms are shared; bad input is refused."""

from __future__ import annotations

import math

import numpy as np
import pytest

from auralservo.acoustics import _energy_kernels as ek
from auralservo.batched import (
    COLLISION,
    PAPERS_LAW,
    RUNNING,
    TIMEOUT,
    BatchedServo,
    BatchedWorld,
    Episode,
    EpisodeRanges,
)
from auralservo.batched import _fast_step as fk
from auralservo.batched import _kernels as bk
from auralservo.core.estimates import CircleEstimate
from auralservo.core.geometry import MicPair
from auralservo.core.servo import Servo
from auralservo.experiments.build import ScenarioBuild
from auralservo.experiments.schema import load_scenario
from auralservo.loop import drive

ROOMY = {"start_x": (1.0, 7.0), "start_y": (1.0, 5.0), "start_theta": (-math.pi, math.pi),
         "source_x": (1.0, 7.0), "source_y": (1.0, 5.0),
         "source_heading": (-math.pi, math.pi), "rt60": (0.3, 0.9),
         "snr_db": (10.0, 30.0)}  # fmt: skip


def _batched_run(world: BatchedWorld, law: BatchedServo):
    poses, energies = [world.pose[0].copy()], [world.energies[0].copy()]
    while True:
        st = world.step(law.commands(world.energies, world.desired_energy))
        poses.append(world.pose[0].copy())
        energies.append(world.energies[0].copy())
        if st.status[0] != RUNNING:
            return np.array(poses), np.array(energies), int(st.status[0])


def _scalar_run(scenario, world: BatchedWorld, ild: str):
    """The real scalar SimulatedWorld and Servo through drive, on the same episode."""
    ep = world.episodes[0]
    sc = scenario.with_overrides(**{"servo.ild": ild, "engine": "energy",
                                    "robot.start": list(ep.start)})  # fmt: skip
    build = ScenarioBuild(sc)
    servo = build.servo()
    servo.set_desired(rho=1.0, energy=float(world.desired_energy[0]))
    run = drive(servo, build.world(), seed=np.random.default_rng(world.acoustic_seeds[0]))
    return run, servo


@pytest.mark.parametrize("ild", ["ratio", "log"])
def test_one_batched_robot_follows_the_scalar_worlds_trajectory_from_the_same_seed(ild):
    scenario = load_scenario("paper-positioning")
    world = BatchedWorld(scenario.with_overrides(**{"servo.ild": ild}), 1)
    world.reset(11)
    law = BatchedServo(ScenarioBuild(world.scenario).servo())
    poses, energies, status = _batched_run(world, law)
    run, _ = _scalar_run(scenario, world, ild)
    k = len(run.t)
    assert status == TIMEOUT and run.outcome.kind == "converged"
    assert poses.shape[0] == k + 1  # the scalar run records every step but the last
    np.testing.assert_allclose(poses[:k], run.pose, rtol=0, atol=1e-12)
    np.testing.assert_allclose(energies[:k, 0], run.e_left, rtol=1e-12)
    np.testing.assert_allclose(energies[:k, 1], run.e_right, rtol=1e-12)


def _batched_run_with_sources(world: BatchedWorld, law: BatchedServo):
    poses, energies, sources = [world.pose[0].copy()], [world.energies[0].copy()], []
    sources.append(world.source[0, :2].copy())
    while True:
        st = world.step(law.commands(world.energies, world.desired_energy))
        poses.append(world.pose[0].copy())
        energies.append(world.energies[0].copy())
        sources.append(world.source[0, :2].copy())
        if st.status[0] != RUNNING:
            return np.array(poses), np.array(energies), np.array(sources)


@pytest.mark.parametrize("name", ["paper-following", "hall-following"])
def test_one_batched_robot_follows_a_moving_source_as_the_scalar_world_does(name):
    # the paper's following task (Fig. 7) and a looping walk in a hall, in the full mode
    scenario = load_scenario(name)
    world = BatchedWorld(scenario, 1)
    world.reset(5)
    law = BatchedServo(ScenarioBuild(world.scenario).servo())
    poses, energies, sources = _batched_run_with_sources(world, law)
    run, _ = _scalar_run(scenario, world, "ratio")
    k = len(run.t)
    assert world.status[0] == TIMEOUT and poses.shape[0] == k + 1
    assert np.ptp(run.source[:, 0]) > 4.0  # the source walked across the room
    np.testing.assert_array_equal(sources[:k], run.source)
    np.testing.assert_allclose(poses[:k], run.pose, rtol=0, atol=1e-12)
    np.testing.assert_allclose(energies[:k, 0], run.e_left, rtol=1e-12)
    np.testing.assert_allclose(energies[:k, 1], run.e_right, rtol=1e-12)
    # the ground truth is taken to the moving source
    truth = world.truth()
    mid = poses[-1, :2] + world.mics.offset * np.array([np.cos(poses[-1, 2]),
                                                         np.sin(poses[-1, 2])])  # fmt: skip
    assert truth["distance"][0] == pytest.approx(np.hypot(*(sources[-1] - mid)), abs=1e-12)


def test_each_robot_hears_the_moving_source_at_its_own_episodes_time():
    world = BatchedWorld("paper-following", 3)
    world.reset(1)
    law = BatchedServo(ScenarioBuild(world.scenario).servo())
    for _ in range(150):  # 7.5 s: the source set off at 5 s
        world.step(law.commands(world.energies, world.desired_energy))
    world.reset_robots(np.array([1]))  # robot 1 begins again: its source too
    world.step(law.commands(world.energies, world.desired_energy))
    path = world.source_path
    assert path.shape == (world.limit + 1, 4) and not path.flags.writeable
    assert BatchedWorld("paper-positioning", 1).source_path is None
    np.testing.assert_array_equal(world.source[[0, 2], :2], path[[151, 151], :2])
    np.testing.assert_array_equal(world.source[1, :2], path[1, :2])
    assert world.source[0, 0] > world.source[1, 0] + 0.3  # 2.5 s at 0.15 m/s apart
    assert world.steps.tolist() == [151, 1, 151]


@pytest.mark.parametrize("name", ["noisy-positioning", "intermittent-following"])
def test_one_batched_robot_hears_a_gated_source_fall_silent_as_the_scalar_world_does(name):
    # silent for the first 2 s; silent before 1 s, then 1 s on and 1 s off, moving from 5 s
    scenario = load_scenario(name).with_overrides(**PAPERS_LAW)
    world = BatchedWorld(scenario, 1)
    world.reset(3)
    law = BatchedServo(ScenarioBuild(world.scenario).servo())
    poses, energies, status = _batched_run(world, law)
    ep = world.episodes[0]
    build = ScenarioBuild(scenario.with_overrides(**{"engine": "energy",
                                                     "robot.start": list(ep.start)}))
    servo = build.servo()
    servo.set_desired(rho=1.0, energy=float(world.desired_energy[0]))
    seed = np.random.default_rng(world.acoustic_seeds[0])
    run = drive(servo, build.world(build.listener(gated=True)), seed=seed)  # a run's listener
    k = len(run.t)
    assert poses.shape[0] in (k, k + 1)  # a wall hit is recorded, a timeout's last step not
    np.testing.assert_allclose(poses[:k], run.pose, rtol=0, atol=1e-12)
    np.testing.assert_allclose(energies[:k, 0], run.e_left, rtol=1e-12)
    np.testing.assert_allclose(energies[:k, 1], run.e_right, rtol=1e-12)
    sounding = world.source_sounding
    assert sounding.shape == (world.limit + 1,) and not sounding.flags.writeable
    on = sounding[:k]
    assert 10 < np.count_nonzero(~on) < k - 10  # both were heard
    # the silences are the noise alone: 20 and 10 dB below the source near E*
    assert np.median(energies[:k][~on]) < 0.2 * np.median(energies[:k][on])
    np.testing.assert_array_equal(sounding[:40], np.arange(40) * world.dt >= (
        1.0 if name == "intermittent-following" else 2.0 - 1e-9))


def test_a_gated_sources_silence_does_not_depend_on_the_pose_and_the_fast_mode_draws_it():
    scenario = load_scenario("noisy-positioning").with_overrides(**PAPERS_LAW)
    n = 32
    worlds = {m: BatchedWorld(scenario, n, ranges=ROOMY, mode=m) for m in ("full", "fast")}
    for w in worlds.values():
        w.reset(7)
    full, fast = worlds["full"], worlds["fast"]
    np.testing.assert_array_equal(full._quiet, fast._quiet)
    # the engine's statistics at zero source power, here at poses all over the room
    i = 3
    par = full.engine_par(i)
    par[ek.P_SIGNAL] = par[ek.P_TAILSCALE] = 0.0
    room = full._rooms[int(full.room[i])]
    out = np.zeros(5)
    for x, y, th in [(1.2, 1.1, 0.3), (6.5, 4.8, -2.0), (4.0, 3.0, 1.0)]:
        m = bk._mics(x, y, th, *full._geom.tolist())
        ek.zone_stats(*full.source[i].tolist(), *m, *full._fxy[i].tolist(), 0.0, par, room.img,
                      room.g, room.wbv, full._kern, out)  # fmt: skip
        np.testing.assert_array_equal(out, full._quiet[i])
    noise = full.par[:, ek.P_NOISE] + full.par[:, ek.P_SELF]
    np.testing.assert_array_equal(full._quiet[:, 0], noise)  # the mean: the noise power
    assert (noise > 0).all()
    # silent for 2 s: both modes draw the silence's statistics with its own deviates
    rng = np.random.default_rng(0)
    for _ in range(20):
        qc = fast._qcursor.copy()
        cmd = np.column_stack([rng.uniform(-0.1, 0.1, n), rng.uniform(-0.5, 0.5, n)])
        full.step(cmd)
        fast.step(cmd)
        np.testing.assert_array_equal(full.stats, full._quiet)
        np.testing.assert_array_equal(fast.stats, fast._quiet)
        for j in range(n):
            want = bk._draw(*full._quiet[j], fast._qnormals[j, qc[j]], fast._qnormals[j, qc[j] + 1])
            np.testing.assert_allclose(fast.energies[j], want, rtol=1e-13)
            np.testing.assert_allclose(full.energies[j], want, rtol=1e-13)
    # the source's deviates wait (silent from the first window): 21 windows of silence
    assert (fast.cursor == 0).all() and (fast._qcursor == 42).all()
    for _ in range(30):  # 2.5 s: the source sounds, its deviates drawn again
        full.step(np.zeros((n, 2)))
    assert (full.stats[:, 0] > noise).all() and (full.cursor == 22).all()  # 2.0-2.5 s
    assert np.median(full.energies) > 10 * np.median(noise)  # SNR 10-30 dB at E*


def test_one_batched_robot_hits_the_wall_where_the_scalar_world_does():
    scenario = load_scenario("paper-positioning")
    # facing away from the source, towards the near wall: the law drives into it
    start = (6.8, 1.0, -0.3)
    world = BatchedWorld(scenario, 1)
    world.reset(3)
    ep = world.episodes[0]
    world.reset_robots([0], [Episode(start, ep.source, ep.heading, ep.rt60, ep.snr_db)])
    law = BatchedServo(ScenarioBuild(world.scenario).servo())
    poses, _, status = _batched_run(world, law)
    run, _ = _scalar_run(scenario, world, "ratio")
    assert status == COLLISION and run.outcome.kind == "collision"
    k = len(run.t)
    assert poses.shape[0] == k + 1
    np.testing.assert_allclose(poses[:k], run.pose, rtol=0, atol=1e-12)


@pytest.mark.parametrize(("task", "ild"), [("ild+energy", "ratio"), ("ild+energy", "log"),
                                           ("ild", "ratio"), ("ild", "log")])  # fmt: skip
def test_the_batched_law_gives_the_scalar_servos_commands(task, ild):
    servo = Servo(MicPair(), task=task, ild=ild)
    servo.set_desired(rho=1.0, energy=2.0)
    rng = np.random.default_rng(0)
    e = np.exp(rng.normal(0.5, 1.5, size=(400, 2)))
    e[0] = (1.0, 1.0)  # rho = 1: x-hat = 0, the bisector
    e[1] = (1e-30, 5.0)  # a huge ILD on the right: the gain vanishes
    e[2] = (0.0, 0.0)  # silence
    e[3] = (0.0, 1.0)  # a silent channel
    e[4] = (np.nan, np.nan)  # a wall hit
    e[5] = (2.0, 2.0)  # at the desired pose: zero error
    got = BatchedServo(servo).commands(e, np.full(400, 2.0))
    want = []
    for left, right in e.tolist():
        if not (math.isfinite(left) and math.isfinite(right)):
            want.append((0.0, 0.0))
        else:
            want.append(tuple(servo.command(left, right)))
    np.testing.assert_allclose(got, np.array(want), rtol=1e-13, atol=1e-300)
    assert np.isfinite(got).all()


def test_the_batched_law_refuses_what_it_does_not_run():
    with pytest.raises(ValueError, match="fixed estimate"):
        BatchedServo(Servo(MicPair(), estimate=CircleEstimate()))
    with pytest.raises(ValueError, match="tasks"):
        BatchedServo(Servo(MicPair(), task="energy"))
    with pytest.raises(TypeError, match="Servo"):
        BatchedServo("ild")  # type: ignore[arg-type]
    for name in ("noisy-positioning", "intermittent-following"):  # the scalar servo's extras
        servo = ScenarioBuild(load_scenario(name)).servo()
        with pytest.raises(ValueError, match="no activity detector"):
            BatchedServo(servo)
    sc = load_scenario("intermittent-following").with_overrides(**{
        "servo.activity.enabled": False})
    with pytest.raises(ValueError, match="no feed-forward"):
        BatchedServo(ScenarioBuild(sc).servo())
    from auralservo.core.frontback import FrontBackProbe

    with pytest.raises(ValueError, match="no front-back probe"):
        BatchedServo(Servo(MicPair(), frontback=FrontBackProbe()))
    with pytest.raises(ValueError, match="saturates by scaling"):
        BatchedServo(Servo(MicPair(), saturation="clip"))
    law = BatchedServo(Servo(MicPair()))
    with pytest.raises(ValueError, match="shape"):
        law.commands(np.ones(4), 1.0)
    with pytest.raises(ValueError, match="desired_energy"):
        law.commands(np.ones((2, 2)), 0.0)


@pytest.mark.parametrize("name", ["paper-positioning", "paper-orientation", "paper-following",
                                  "paper-quadrotor"])  # fmt: skip
def test_the_fast_modes_mean_energies_are_the_full_models(name):
    """The fast mode's own image sum must stay the engine's model: if the engine's physics
    changes, this fails until ``batched._fast_step._means`` follows. Without the coherent
    pairs (a zero coherence table in both) they agree within 0.6 % per pose and 0.1 % on
    average (the reflections' mean kernel energy, the cubic air table);
    with them, the fast mode keeps only the floor/ceiling pairs: within 2 dB at every pose
    and 0.1 dB on average."""
    sc = load_scenario(name)
    traj = sc["source"]["trajectory"]
    if traj["kind"] != "static":  # the room is what matters: a static white source in it
        sc = sc.with_overrides(**{"source.trajectory": {"kind": "static", "position": [1.5, 3.0]},
                                  "source.signal": {"kind": "white", "power": 1.0}})  # fmt: skip
    world = BatchedWorld(sc, 64, ranges={k: v for k, v in ROOMY.items() if k != "rt60"})
    world.reset(5)
    t = world._tables()
    img, img_off, g, g_off, wbv, wbv_off, imt = t.img, t.img_off, t.g, t.g_off, t.wbv, \
        t.wbv_off, t.imt
    rng = np.random.default_rng(1)
    full, fast = np.zeros(5), np.zeros(5)
    zone = sc["environment"]["zones"][0]
    lx, ly = zone["size"][:2]
    level, dev = [], []
    for i in range(world.n):
        r = world.room[i]
        pose = (rng.uniform(0.05, lx - 0.05), rng.uniform(0.05, ly - 0.05), rng.uniform(-3, 3))
        mics = np.array(bk._mics(*pose, *world._geom.tolist()))
        args = (*world.source[i].tolist(), *mics.tolist(), math.cos(world.facing[i]),
                math.sin(world.facing[i]))  # fmt: skip
        sl = slice(img_off[r], img_off[r + 1])
        tables = (img[sl], g[g_off[r]:g_off[r + 1]], wbv[wbv_off[r]:wbv_off[r + 1]], world._kern)
        fast_rest = (t.acoef, t.inv_dmax[r])
        # the engine's own kernel, on the engine's packed parameters (scalars and tables)
        par = world.engine_par(i)
        s_full = ek.zone_stats(*args, 0.0, par, *tables, full)
        s_fast = fk.zone_means(*args, world.par[i], r, *fast_rest, t.coh, imt, t.pairs,
                               t.npair[r], world._coef, world._kbar, fast)  # fmt: skip
        assert s_full == s_fast
        if s_full != ek.OK:
            continue
        level.append(10 * np.log10(fast[:2] / full[:2]))
        at = int(par[ek.P_COHAT])
        par[at : at + int(par[ek.P_COHN])] = 0.0  # no coherent pairs
        ek.zone_stats(*args, 0.0, par, *tables, full)
        fk.zone_means(*args, world.par[i], r, *fast_rest, np.zeros_like(t.coh), imt, t.pairs,
                      t.npair[r], world._coef, world._kbar, fast)  # fmt: skip
        # the reflections take the kernel energy's mean (it spans 0.979-1.0 over the
        # fractional delays) and the air table is a cubic (within 0.45 %): measured within
        # 0.5 % at single poses (paper-quadrotor's room), unbiased on average
        np.testing.assert_allclose(fast[:2], full[:2], rtol=6e-3)
        dev.append(fast[:2] / full[:2] - 1.0)
    assert abs(np.mean(dev)) < 1e-3
    level = np.array(level)
    assert len(level) > 40
    assert np.abs(level).max() < 2.0 and np.abs(level.mean(axis=0)).max() < 0.1


def test_the_fast_modes_coherent_pairs_are_the_coinciding_floor_and_ceiling_images():
    sc = load_scenario("paper-positioning")  # source and microphones 0.4 m high: pairs
    world = BatchedWorld(sc, 1)
    world.reset(0)
    room = world._rooms[0]
    imt, pairs = room.imt, room.pairs
    assert pairs.shape[0] == 2 and pairs.shape[1] >= 2 and (pairs[0] < pairs[1]).all()
    for i, j in pairs.T.tolist():
        assert np.array_equal(imt[[0, 1, 3, 4], i], imt[[0, 1, 3, 4], j])  # horizontal part
        dz = np.abs(0.4 - (imt[2] * 0.4 + imt[5]))
        assert abs(dz[i] - dz[j]) < bk.PAIR_TOLERANCE
    higher = bk.vertical_pairs(imt, 1.3, 0.4)  # a source 0.9 m above the microphones
    assert higher.shape[1] < pairs.shape[1]


def test_the_fast_modes_padded_image_rows_change_neither_the_means_nor_the_pairs():
    sc = load_scenario("paper-positioning")
    world = BatchedWorld(sc, 4, ranges={k: v for k, v in ROOMY.items() if k != "rt60"})
    world.reset(3)
    room = world._rooms[0]
    plain = np.ascontiguousarray(room.img.T, dtype=np.float32)
    padded = room.imt
    assert padded.shape[1] % bk.LANES == 0 and padded.shape[1] > plain.shape[1]
    np.testing.assert_array_equal(padded[:, : plain.shape[1]], plain)
    np.testing.assert_array_equal(bk.vertical_pairs(padded, world.height, world.mics.height),
                                  room.pairs)  # fmt: skip
    assert np.array_equal(bk.pad_rows(padded), padded)  # already whole vectors
    a, b = np.zeros(5), np.zeros(5)
    for i in range(world.n):
        mics = bk._mics(*world.pose[i].tolist(), *world._geom.tolist())
        args = (*world.source[i].tolist(), *mics, math.cos(world.facing[i]),
                math.sin(world.facing[i]), world.par[i], 0, room.acoef[None], room.inv_dmax,
                world._coh)  # fmt: skip
        rest = (room.pairs[None], room.pairs.shape[1], world._coef, world._kbar)
        assert fk.zone_means(*args, plain[None], *rest, a) == ek.OK
        assert fk.zone_means(*args, padded[None], *rest, b) == ek.OK
        assert np.all(a[:3] > 0.0)
        np.testing.assert_allclose(b[:3], a[:3], rtol=1e-6)  # float32 sums, reordered


def test_the_fast_modes_draw_is_the_engines_draw_to_rounding():
    rng = np.random.default_rng(4)
    for _ in range(200):
        m0, m1 = rng.uniform(1e-6, 1.0, 2)
        c00, c11 = (rng.uniform(0.01, 2.0) * m * m for m in (m0, m1))
        c01 = rng.uniform(-0.9, 0.9) * math.sqrt(c00 * c11)
        g0, g1 = rng.standard_normal(2) * 3.0
        ref = bk._draw(m0, m1, c00, c01, c11, g0, g1)
        got = bk._draw_fast(m0, m1, c00, c01, c11, g0, g1)
        np.testing.assert_allclose(got, ref, rtol=1e-14, atol=0.0)
    assert bk._draw_fast(1.0, 1.0, 100.0, 0.0, 100.0, -5.0, -5.0) == (0.0, 0.0)  # clipped


def test_the_fast_modes_relative_covariance_is_the_full_models_at_its_table_poses():
    sc = load_scenario("paper-positioning")
    full = BatchedWorld(sc, 8, ranges=ROOMY)
    fast = BatchedWorld(sc, 8, ranges=ROOMY, mode="fast")
    full.reset(2)
    fast.reset(2)
    tab = fast.rel_cov  # (robots, poses, 4): direct share, then the relative covariance
    assert (np.diff(tab[:, :, 0], axis=1) >= 0).all() and (tab[:, :, 0] > 0).all()
    assert (tab[:, :, 0] < 1).all() and (tab[:, :, 1] > 0).all()
    # at the start (the table's far end), the fast covariance relative to its means is the
    # full model's; the means differ by the coherent pairs the fast mode leaves out
    def relative(st):
        m0, m1 = st[:, 0], st[:, 1]
        return np.column_stack([st[:, 2] / m0**2, st[:, 3] / (m0 * m1), st[:, 4] / m1**2])

    np.testing.assert_allclose(relative(fast.stats), relative(full.stats), rtol=1e-12)
    assert np.abs(10 * np.log10(fast.stats[:, :2] / full.stats[:, :2])).max() < 2.0


def test_rooms_are_built_once_per_rt60_value_and_shared_between_robots():
    sc = load_scenario("paper-positioning")
    world = BatchedWorld(sc, 200, ranges=EpisodeRanges(ROOMY, rt60_step=0.1))
    world.reset(0)
    rt60s = {ep.rt60 for ep in world.episodes}
    assert rt60s <= {0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9}
    assert world.n_rooms == len(rt60s) >= 4
    t = world._tables()
    img, g = t.img, t.g
    assert g.shape[0] == sum(r.g.shape[0] for r in world._rooms)  # one table per room
    assert img.shape[0] == 63 * world.n_rooms  # order 3: 63 images


def test_the_same_seed_gives_the_same_batch_and_robots_differ():
    sc = load_scenario("paper-positioning")
    a, b = BatchedWorld(sc, 16, ranges=ROOMY), BatchedWorld(sc, 16, ranges=ROOMY)
    ea, eb = a.reset(9).copy(), b.reset(9).copy()
    np.testing.assert_array_equal(ea, eb)
    np.testing.assert_array_equal(a.pose, b.pose)
    assert len({tuple(p) for p in a.pose.tolist()}) == 16
    cmd = np.tile([0.1, 0.2], (16, 2 // 2)).reshape(16, 2)
    for _ in range(5):
        a.step(cmd)
        b.step(cmd)
    np.testing.assert_array_equal(a.energies, b.energies)
    c = BatchedWorld(sc, 16, ranges=ROOMY)
    c.reset(10)
    assert not np.array_equal(c.pose, a.pose)


def test_drawn_episodes_lie_in_their_ranges_and_inside_the_room():
    sc = load_scenario("paper-positioning")
    world = BatchedWorld(sc, 100, ranges=ROOMY)
    world.reset(4)
    for ep in world.episodes:
        assert 1.0 <= ep.start[0] <= 7.0 and 1.0 <= ep.start[1] <= 5.0
        assert 0.3 <= ep.rt60 <= 0.9 and 10.0 <= ep.snr_db <= 30.0
        assert abs(round(ep.rt60 / 0.05) * 0.05 - ep.rt60) < 1e-9
    assert (world.truth()["distance"] >= 0.5).all()
    assert np.isfinite(world.energies).all() and (world.desired_energy > 0).all()


def test_bad_input_is_refused_with_a_clear_error():
    sc = load_scenario("paper-positioning")
    with pytest.raises(ValueError, match="n must be"):
        BatchedWorld(sc, 0)
    with pytest.raises(ValueError, match="mode"):
        BatchedWorld(sc, 1, mode="quick")
    with pytest.raises(ValueError, match="one zone"):
        BatchedWorld("paper-navigation", 1)
    with pytest.raises(ValueError, match="one zone"):
        BatchedWorld("freefield", 1)
    with pytest.raises(ValueError, match="static source"):
        BatchedWorld("paper-following", 1, mode="fast")
    with pytest.raises(ValueError, match="moving source"):
        BatchedWorld("paper-following", 1, ranges={"source_x": (1.0, 2.0)})
    with pytest.raises(ValueError, match="needs engine"):
        BatchedWorld("paper-quadrotor", 1)  # a non-stationary signal: no energy engine
    following = BatchedWorld("paper-following", 1)
    following.reset(0)
    ep = following.episodes[0]
    with pytest.raises(ValueError, match="trajectory"):
        following.reset_robots([0], [Episode(ep.start, (2.0, 3.0), ep.heading, ep.rt60,
                                             ep.snr_db)])  # fmt: skip
    with pytest.raises(ValueError, match="unknown key"):
        EpisodeRanges({"start_z": (0, 1)})
    with pytest.raises(ValueError, match="low <= high"):
        EpisodeRanges({"start_x": (2, 1)})
    world = BatchedWorld(sc, 2)
    with pytest.raises(RuntimeError, match="reset"):
        world.step(np.zeros((2, 2)))
    world.reset(0)
    with pytest.raises(ValueError, match="shape"):
        world.step(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="finite"):
        world.step(np.full((2, 2), np.nan))


def test_the_fast_modes_unicycle_is_the_full_models_to_rounding():
    rng = np.random.default_rng(0)
    n = 400
    omega = rng.choice([0.0, 1e-10, 1.0], n) * rng.uniform(-3.0, 3.0, n)
    omega[:3] = (40.0, -40.0, 1e-12)  # turns beyond the polynomials' range, a near-straight
    cmd = np.column_stack([rng.uniform(-0.5, 0.5, n), omega])
    pose = np.column_stack([rng.uniform(1, 7, n), rng.uniform(1, 5, n), rng.uniform(-3.1, 3.1, n)])
    pose[3, 2] = math.pi
    geom = np.array([0.3, 0.31, 0.4])
    box = np.array([[1.5, 1.5, 6.5, 4.5, 1.2, 1.2, 6.8, 4.8]])  # some poses leave it
    ring = np.zeros((1, 2))
    room = np.zeros(n, dtype=np.int64)
    hits = 0
    for i in range(n):
        a, b = pose.copy(), pose.copy()
        steps, e = np.zeros(n, dtype=np.int64), np.zeros((n, 2))
        ok_a, m_a = bk._move(i, cmd, 0.05, steps, a, geom, box, ring, room, e, steps.copy())
        ok_b, m_b = bk._move_fast(i, cmd, 0.05, steps, b, geom, box, ring, room, e, steps.copy())
        assert ok_a == ok_b
        hits += not ok_a
        np.testing.assert_allclose(b[i, :2], a[i, :2], rtol=0, atol=1e-12)
        assert abs(math.remainder(b[i, 2] - a[i, 2], 2 * math.pi)) < 1e-12
        assert -math.pi < b[i, 2] <= math.pi
        np.testing.assert_allclose(m_b, m_a, rtol=0, atol=1e-12)
    assert 0 < hits < n


def test_the_fast_step_moves_as_the_full_model_and_draws_as_the_engine():
    """The fast mode's staged step (``_fast_step``): with the same commands, the same poses
    and wall hits as the full model's (its heading's cosine and sine kept and rotated,
    renormalised: to rounding over 60 steps, turns beyond the Taylor range included);
    each window the engine's draw from the step's statistics and the robot's deviates."""
    sc = load_scenario("paper-positioning")
    n = 96
    fast = BatchedWorld(sc, n, ranges=ROOMY, mode="fast")
    full = BatchedWorld(sc, n, ranges=ROOMY)
    fast.reset(4)
    full.reset(4)
    rng = np.random.default_rng(2)
    omega = rng.choice([0.0, 1.0, 20.0], n) * rng.uniform(-1.0, 1.0, n)  # 20 rad/s: > 0.5 rad
    cmd = np.column_stack([rng.uniform(-1.0, 1.0, n), omega])
    hits = 0
    for _ in range(60):
        running = fast.status == RUNNING
        cursor = fast.cursor.copy()
        fast.step(cmd)
        full.step(cmd)
        np.testing.assert_array_equal(fast.status, full.status)
        np.testing.assert_allclose(fast.pose[:, :2], full.pose[:, :2], rtol=0, atol=1e-12)
        wrapped = np.remainder(fast.pose[:, 2] - full.pose[:, 2] + math.pi, 2 * math.pi) - math.pi
        assert np.abs(wrapped).max() < 1e-12
        heard = running & (fast.status != COLLISION)
        hits += int(np.count_nonzero(running & (fast.status == COLLISION)))
        assert np.isnan(fast.energies[running & ~heard]).all()
        for i in np.flatnonzero(heard):
            st, c = fast.stats[i], cursor[i]
            want = bk._draw(*st, fast.normals[i, c], fast.normals[i, c + 1])
            np.testing.assert_allclose(fast.energies[i], want, rtol=1e-13)
    assert hits > 5  # some robots hit a wall


def test_the_fast_steps_table_search_is_the_per_robot_one():
    rng = np.random.default_rng(3)
    tab = np.zeros((1, 8, 4))
    tab[0, :, 0] = np.sort(rng.uniform(0.1, 0.6, 8))
    tab[0, 3, 0] = tab[0, 2, 0]  # a repeated share
    tab[0, :, 1:] = rng.uniform(0.5, 2.0, (8, 3))
    shares = np.concatenate([rng.uniform(0.0, 0.7, 200), tab[0, :, 0]])
    for s in shares:
        np.testing.assert_allclose(fk._relative_at(tab, 0, s), bk._relative(tab[0], s),
                                   rtol=1e-15)  # fmt: skip
