"""The learned policy and its cross-entropy search (auralservo.gym.cem), and the vector
environment's frames."""

from __future__ import annotations

import math

import gymnasium
import numpy as np
import pytest

import auralservo.gym as ag
from auralservo.batched import Episode
from auralservo.gym import AuralServoVectorEnv, cem
from auralservo.gym.render import top_view

RANGES = {"start_x": (2.0, 7.5), "start_y": (0.7, 5.3), "start_theta": (-math.pi, math.pi),
          "rt60": (0.55, 0.6), "snr_db": (15.0, 25.0)}  # fmt: skip
LIMITS = (0.5, 1.0)


def _short(seconds: float = 4.0):
    return ag.env._load("paper-positioning", "energy").with_overrides(duration=seconds)


def _episodes(k: int, seed: int) -> list[Episode]:
    venv = AuralServoVectorEnv(k, _short(), ranges=RANGES, mode="fast")
    venv.reset(seed=seed)
    return list(venv.world.episodes)


def test_the_policy_is_mirror_symmetric_and_stays_within_the_limits():
    rng = np.random.default_rng(0)
    theta = rng.normal(0.0, 2.0, cem.N_PARAMS)
    obs = np.column_stack([rng.normal(0, 2, 50), rng.uniform(0.01, 20, 50),
                           rng.uniform(-0.5, 0.5, 50), rng.uniform(-1, 1, 50)])  # fmt: skip
    mirror = obs * [-1.0, 1.0, 1.0, -1.0]  # left and right swapped: ln rho and omega flip
    a, b = cem.MirrorPolicy(50, LIMITS), cem.MirrorPolicy(50, LIMITS)
    for step in range(3):  # the memory too: the same energies give the same trend
        louder = [1.0, 1.1**step, 1.0, 1.0]
        ca, cb = a.act(theta, obs * louder), b.act(theta, mirror * louder)
        np.testing.assert_allclose(cb[:, 0], ca[:, 0], rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(cb[:, 1], -ca[:, 1], rtol=1e-12, atol=1e-15)
    assert np.all(np.abs(ca) <= LIMITS) and np.isfinite(ca).all()
    with pytest.raises(ValueError, match="obs"):
        a.act(theta, obs[:, :2])
    with pytest.raises(ValueError, match="theta"):
        a.act(np.full(cem.N_PARAMS, math.nan), obs)


def test_the_energy_trend_remembers_a_falling_energy():
    p = cem.MirrorPolicy(1, LIMITS)
    for k in range(30):  # E falls by 2 % a step
        even, _ = p.features(np.array([[0.0, 0.98**k, 0.5, 0.0]]))
    trend = even[0, 3]
    assert trend < 0 and trend == pytest.approx(math.log(0.98) / cem.TREND_SCALE, rel=0.1)
    p.reset()
    even, _ = p.features(np.array([[0.0, 0.5, 0.5, 0.0]]))
    assert even[0, 3] == 0.0


def test_the_score_puts_success_first_then_nearness_and_a_wall_hit_last():
    d = np.array([0.8, 0.85, 0.9, 1.5, 0.8])
    b = np.radians([0.0, 4.0, 2.0, 30.0, 0.0])
    wall = np.array([False, False, False, False, True])
    s = cem.episode_score(d, b, wall, 0.8)
    assert s[0] == pytest.approx(1.5) and 1.0 < s[1] < s[0]  # both successes, nearer is better
    assert 0.0 < s[3] < s[2] < 1.0  # misses: the nearer ranks higher, below any success
    assert s[4] == -1.0


def test_the_fit_to_the_log_ild_law_turns_and_drives_as_the_law_does():
    eps = _episodes(2, 3)
    venv = AuralServoVectorEnv(2, _short(), ranges=RANGES, mode="fast", include_command=True)
    theta = cem.fit_to_law(venv, eps, seed=3)
    assert theta.shape == (cem.N_PARAMS,) and np.isfinite(theta).all()
    p = cem.MirrorPolicy(2, LIMITS)
    # far from the source (E = E* / 4), source to the right (+3 dB) then to the left
    cmd = p.act(theta, np.array([[0.7, 0.25, 0.0, 0.0], [-0.7, 0.25, 0.0, 0.0]]))
    assert cmd[0, 0] > 0.05 and cmd[0, 1] < -0.05  # forward, turning right (clockwise)
    assert cmd[1, 1] > 0.05


def test_training_is_seeded_and_never_loses_its_best():
    eps = _episodes(2, 1)
    population = 4
    runs = []
    for seed in (5, 5, 6):
        venv = AuralServoVectorEnv(population * len(eps), _short(), ranges=RANGES, mode="fast",
                                   include_command=True)  # fmt: skip
        runs.append(cem.train(venv, eps, iterations=3, population=population, seed=seed,
                              spread=1.0))  # fmt: skip
    a, b, c = runs
    np.testing.assert_array_equal(a.theta, b.theta)
    assert a.best == b.best and a.population_best == b.population_best
    assert not np.array_equal(a.theta, c.theta) or a.best != c.best
    for r in runs:
        assert r.best == list(np.maximum.accumulate(r.population_best))
        assert r.best[0] >= r.start_score
        # candidate 0 of each later iteration is the best so far, run again on the same
        # robots and streams: it scores exactly the same
        for i in range(1, len(r.best)):
            assert r.population_best[i] >= r.best[i - 1]
    with pytest.raises(ValueError, match="population"):
        cem.train(venv, eps, iterations=1, population=3, seed=0)
    with pytest.raises(ValueError, match="objective"):
        cem.train(venv, eps, iterations=1, population=population, seed=0, objective="x")


def test_the_vector_environment_renders_a_frame_per_robot_and_restarts_paths():
    one_room = dict(RANGES, rt60=(0.6, 0.6))
    venv = gymnasium.make_vec(ag.ENV_ID, num_envs=2, vectorization_mode="vector_entry_point",
                              ranges=one_room, render_mode="rgb_array")  # fmt: skip
    assert venv.render_mode == "rgb_array" and "rgb_array" in venv.metadata["render_modes"]
    venv.reset(seed=0)
    ep = Episode((7.0, 3.0, 0.0), (1.5, 3.0), 0.0, 0.6, 20.0)  # 1 m from the wall, facing it
    venv.world.reset_robots([0], [ep])
    act = np.array([[0.5, 0.0], [0.2, 0.3]])
    for _ in range(100):
        *_, terminated, truncated, _ = venv.step(act)
        if terminated[0]:
            break
    frames = venv.render()
    assert isinstance(frames, tuple) and len(frames) == 2
    for f in frames:
        assert f.shape == (400, 480, 3) and f.dtype == np.uint8
        red = (f[:, :, 0] > 180) & (f[:, :, 1] < 80) & (f[:, :, 2] < 80)
        assert red.any()  # the source
    assert not np.array_equal(frames[0], frames[1])  # each robot its own episode
    # at the autoreset step robot 0 starts again: its frame shows its new start alone
    venv.step(act)
    zone = venv.world.scenario["environment"]["zones"][0]
    rooms = [(tuple(zone["origin"][:2]), tuple(zone["size"][:2]))]
    alone = top_view(rooms, venv.world.source[0, :2], venv.world.pose[0][None],
                     venv.world.mics.offset)  # fmt: skip
    np.testing.assert_array_equal(venv.render()[0], alone)
    assert AuralServoVectorEnv(1).render() is None
    with pytest.raises(ValueError, match="render_mode"):
        AuralServoVectorEnv(1, render_mode="human")


def test_rendering_keeps_only_the_poses_of_the_episodes_in_progress(monkeypatch):
    import auralservo.gym.vector as gv

    monkeypatch.setattr(gv, "TRACE_TRIM", 1)
    venv = AuralServoVectorEnv(1, ranges=dict(RANGES, rt60=(0.6, 0.6)), render_mode="rgb_array")
    venv.reset(seed=0)
    venv.world.reset_robots([0], [Episode((7.0, 3.0, 0.0), (1.5, 3.0), 0.0, 0.6, 20.0)])
    steps = 0
    while not venv.step([[0.5, 0.0]])[2][0]:
        steps += 1
    assert 10 < steps < 100 and len(venv._trace) == steps + 2  # the start and every step
    venv.step([[0.5, 0.0]])  # the autoreset: the old episode's poses go
    assert len(venv._trace) == 1 and venv._began[0] == 0
    np.testing.assert_array_equal(venv._trace[0][0], venv.world.pose[0])


def test_the_rollouts_tracking_error_is_the_mean_distance_error_over_each_episode():
    eps = _episodes(4, 7)
    venv = AuralServoVectorEnv(4, _short(2.0), mode="fast", include_command=True)
    still = cem.rollout(venv, lambda obs, alive: np.zeros((4, 2)), eps, 7)
    # standing still: the distance never changes, so its mean error is the final one
    np.testing.assert_allclose(still["tracking"], np.abs(still["distance"] - 0.8), rtol=1e-12)
    # turning on the spot swings the microphones' midpoint round the axle: the distance
    # changes every step; the controller sees each step's distance before the next
    seen = []

    def turn(obs, alive):
        seen.append(venv.world.truth()["distance"])
        return np.tile([0.0, 0.5], (4, 1))

    turning = cem.rollout(venv, turn, eps, 7)
    steps = np.vstack(seen[1:] + [turning["distance"]])  # after steps 1 .. 40
    assert steps.shape == (40, 4) and np.ptp(steps, axis=0).min() > 0.02
    np.testing.assert_allclose(turning["tracking"], np.abs(steps - 0.8).mean(axis=0),
                               rtol=1e-12)  # fmt: skip
