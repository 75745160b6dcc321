"""The batched world's fast mode against its full model, in the built-in scenarios' rooms.

For each one-room built-in scenario (its room; a static white source where the scenario's
moves or is not stationary; a source that always sounds, and the paper's law without the
servo's activity detector and feed-forward, where the scenario gates it), at 512 random
poses (robot anywhere in the room facing anywhere, each with an episode's source, anywhere
in the room and facing anywhere, and that episode's fast-mode table, built between its
own start and desired pose):

- the bias of the mean level (E_M, dB) and of the mean ILD (dB) of the fast mode's
  energies against the full model's (its step's mean energies: the direct path per pose,
  the rest of the image part from the episode's reflection grid, sampled in single
  precision, with the fitted kernel-energy and air polynomials, the reflections at the
  kernel energy's mean, and of the coherent pairs only the floor/ceiling pairs);
- the bias of the level and ILD of the draws (mean of the dB values over 4000 draws per
  pose, the same normal deviates for both modes), and the ratio of the ILD draws' spread
  (the fast mode interpolates the relative covariance in the direct path's share of the
  energy, from a table of 8 poses per episode between the desired pose and the start);

then the analytic law's success rate under both modes on the same 256 episodes (same
seeds: the same starts and the same deviates), with the scenario's task: final distance
within 10 % of the teaching distance (energy tasks) and bearing within 5 degrees, and no
wall hit.

    python benchmarks/validate_fast_mode.py
"""

from __future__ import annotations

import math

import numpy as np

from auralservo.acoustics import _energy_kernels as ek
from auralservo.batched import PAPERS_LAW, RUNNING, BatchedServo, BatchedWorld
from auralservo.batched import _fast_step as fk
from auralservo.batched import _kernels as bk
from auralservo.experiments.build import ScenarioBuild
from auralservo.experiments.schema import builtin_scenarios, load_scenario
from auralservo.simulation.results import BEARING_TOL_DEG, DISTANCE_TOL

POSES = 512
DRAWS = 4000
EPISODES = 256


def draw(stats: np.ndarray, g0: np.ndarray, g1: np.ndarray) -> np.ndarray:
    """``EnergyEngine._draw`` over (n, 5) statistics and (n, k) deviates: (n, k, 2)."""
    m0, m1, c00, c01, c11 = (stats[:, k : k + 1] for k in range(5))
    v0, v1 = np.maximum(c00, 1e-300), np.maximum(c11, 1e-300)
    rho = np.clip(c01 / np.sqrt(v0 * v1), -0.999, 0.999)
    a0 = 1.0 / (9.0 * np.maximum(m0 * m0 / v0, 1.0))
    a1 = 1.0 / (9.0 * np.maximum(m1 * m1 / v1, 1.0))
    z1 = rho * g0 + np.sqrt(1.0 - rho * rho) * g1
    b0 = np.maximum(1.0 - a0 + g0 * np.sqrt(a0), 0.0)
    b1 = np.maximum(1.0 - a1 + z1 * np.sqrt(a1), 0.0)
    return np.stack([m0 * b0**3, m1 * b1**3], axis=2)


def room_scenario(name: str):
    sc = load_scenario(name)
    if len(sc["environment"]["zones"]) != 1:
        return None
    changes = {"engine": "energy"}
    if sc["source"]["trajectory"]["kind"] != "static":
        changes["source.trajectory"] = {"kind": "static", "position": [1.5, 3.0]}
    if sc["source"]["signal"]["kind"] not in ("white", "pink"):
        changes["source.signal"] = {"kind": "white", "power": 1.0}
    # the room's acoustics and the paper's law: a source that always sounds, no extras
    changes["source.gate"] = {"onset": 0.0, "on": 0.0, "off": 0.0}
    changes.update(PAPERS_LAW)
    return sc.with_overrides(**changes)


def ranges_for(sc, with_source: bool) -> dict:
    zone = sc["environment"]["zones"][0]
    (ox, oy), (lx, ly) = zone["origin"], zone["size"][:2]
    r = {"start_x": (ox + 0.5, ox + lx - 0.5), "start_y": (oy + 0.5, oy + ly - 0.5),
         "start_theta": (-math.pi, math.pi)}  # fmt: skip
    if with_source:
        r.update(source_x=(ox + 0.4, ox + lx - 0.4), source_y=(oy + 0.4, oy + ly - 0.4),
                 source_heading=(-math.pi, math.pi))  # fmt: skip
    return r


def bias(sc) -> dict:
    world = BatchedWorld(sc, POSES, ranges=ranges_for(sc, True), mode="fast")
    world.reset(1)
    t = world._tables()
    img, img_off, g, g_off, wbv, wbv_off = (t.img, t.img_off, t.g, t.g_off, t.wbv,
                                            t.wbv_off)  # fmt: skip
    full = np.zeros((POSES, 5))
    fast = np.zeros((POSES, 5))
    zone = sc["environment"]["zones"][0]
    (ox, oy), (lx, ly) = zone["origin"], zone["size"][:2]
    rng = np.random.default_rng(3)  # poses of their own, not the episodes' table poses
    for i in range(POSES):
        r = world.room[i]
        pose = (ox + rng.uniform(0.5, lx - 0.5), oy + rng.uniform(0.5, ly - 0.5),
                rng.uniform(-math.pi, math.pi))  # fmt: skip
        m = bk._mics(*pose, *world._geom.tolist())
        args = (*world.source[i].tolist(), *m, math.cos(world.facing[i]),
                math.sin(world.facing[i]))  # fmt: skip
        ek.zone_stats(*args, 0.0, world.engine_par(i), img[img_off[r]:img_off[r + 1]],
                      g[g_off[r]:g_off[r + 1]], wbv[wbv_off[r]:wbv_off[r + 1]], world._kern,
                      full[i])  # fmt: skip
        fk.step_means(world.source[i], *args[9:11], m[0], m[1], m[3], m[4], m[2],
                      float(world._noise[i]), r, t.rpar, t.acoef, t.inv_dmax, t.imt, t.late_ea,
                      world._grid[i], *world._grid_shape, world._grid_inv, t.coh, t.pairs,
                      t.npair, world._coef, world._kbar, t.halvings,
                      fast[i])  # fmt: skip
        f0, f1 = fast[i, 0], fast[i, 1]
        rc = bk._relative(world.rel_cov[i], fast[i, 2])  # at this pose's direct share
        fast[i, 2:] = (rc[0] * f0 * f0, rc[1] * f0 * f1, rc[2] * f1 * f1)
    db = 10.0 / math.log(10.0)
    level = db * np.log((fast[:, 0] + fast[:, 1]) / (full[:, 0] + full[:, 1]))
    ild = db * (np.log(fast[:, 1] / fast[:, 0]) - np.log(full[:, 1] / full[:, 0]))
    rng = np.random.default_rng(2)
    g0, g1 = rng.standard_normal((POSES, DRAWS)), rng.standard_normal((POSES, DRAWS))
    d_full, d_fast = draw(full, g0, g1), draw(fast, g0, g1)

    def dbs(d):
        return db * np.log(0.5 * d[..., 0] + 0.5 * d[..., 1]), db * np.log(d[..., 1] / d[..., 0])

    lf, if_ = dbs(d_full)
    ls, is_ = dbs(d_fast)
    return {
        "level_mean": float(np.mean(level)), "level_max": float(np.max(np.abs(level))),
        "ild_mean": float(np.mean(ild)), "ild_max": float(np.max(np.abs(ild))),
        "draw_level": float(np.mean(ls.mean(1) - lf.mean(1))),
        "draw_level_max": float(np.max(np.abs(ls.mean(1) - lf.mean(1)))),
        "draw_ild": float(np.mean(is_.mean(1) - if_.mean(1))),
        "draw_ild_max": float(np.max(np.abs(is_.mean(1) - if_.mean(1)))),
        "spread_ratio": float(np.median(is_.std(1) / if_.std(1))),
        "spread_lo": float(np.percentile(is_.std(1) / if_.std(1), 5)),
        "spread_hi": float(np.percentile(is_.std(1) / if_.std(1), 95)),
        "ild_std_full": float(np.median(if_.std(1))),
    }  # fmt: skip


def success(sc, mode: str) -> float:
    world = BatchedWorld(sc, EPISODES, ranges=ranges_for(sc, False), mode=mode)
    world.reset(7)
    servo = ScenarioBuild(world.scenario).servo()
    law = BatchedServo(servo)
    energy_task = servo.task.uses_energy
    d_star = world.teach_distance
    ok = np.zeros(EPISODES, dtype=bool)
    ended = np.zeros(EPISODES, dtype=bool)
    cmd = np.zeros((EPISODES, 2))
    while not ended.all():
        law.commands(world.energies, world.desired_energy, out=cmd)
        st = world.step(cmd)
        new = (st.status != RUNNING) & ~ended
        if new.any():
            t = world.truth()
            good = np.degrees(np.abs(t["bearing"])) <= BEARING_TOL_DEG
            if energy_task:
                good &= np.abs(t["distance"] - d_star) <= DISTANCE_TOL * d_star
            ok[new] = (good & st.truncated)[new]
            ended |= new
    return float(ok.mean())


def main() -> None:
    print(f"fast mode against the full model: {POSES} poses per room, {DRAWS} draws each; "
          f"the law on {EPISODES} episodes per mode")  # fmt: skip
    print("| scenario (room) | mean level bias, dB (max) | mean ILD bias, dB (max) | "
          "draws: level bias, dB (max) | draws: ILD bias, dB (max) | ILD spread fast/full, "
          "median (5-95 %) | law success, full | law success, fast |")
    print("|---|---|---|---|---|---|---|---|")
    for name in sorted(builtin_scenarios()):
        sc = room_scenario(name)
        if sc is None:
            continue
        zone = sc["environment"]["zones"][0]
        b = bias(sc)
        s_full, s_fast = success(sc, "full"), success(sc, "fast")
        size = " x ".join(f"{v:g}" for v in zone["size"])
        print(f"| {name} ({size} m, RT60 {zone['rt60']:g} s, task {sc['servo']['task']}) | "
              f"{b['level_mean']:+.5f} ({b['level_max']:.5f}) | "
              f"{b['ild_mean']:+.5f} ({b['ild_max']:.5f}) | "
              f"{b['draw_level']:+.5f} ({b['draw_level_max']:.5f}) | "
              f"{b['draw_ild']:+.5f} ({b['draw_ild_max']:.5f}) | "
              f"{b['spread_ratio']:.3f} ({b['spread_lo']:.3f}-{b['spread_hi']:.3f}) | "
              f"{s_full:.1%} | {s_fast:.1%} |")  # fmt: skip


if __name__ == "__main__":
    main()
