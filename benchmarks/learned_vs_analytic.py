"""A policy learned by the cross-entropy method against the paper's law and the log-ILD law.

The policy is :class:`auralservo.gym.cem.MirrorPolicy`: ten numbers, u and omega as tanh
of linear maps of ln rho, ln(E / E*), the energy's trend (its one memory) and the last
command, mirror-symmetric in left and right. The search (:func:`auralservo.gym.cem.train`,
NumPy only) starts at the policy fitted to the log-ILD law's commands on its own rollouts
of other episodes (:func:`~auralservo.gym.cem.fit_to_law`, 128 by default), runs every
candidate on the same training episodes of the vector environment (the fast mode; the
full one for a moving source) and scores it by the comparison's own success criterion,
smoothed (:func:`~auralservo.gym.cem.episode_score`).

Then, on the same held-out episodes (other seeds) in the full model, the script runs the
learned policy, its starting point (the fit to the log-ILD law), the paper's law
(s = rho) and the log-ILD law (s = ln rho), and the learned policy again in the fast mode
(positioning only), and prints a table: success rate (final distance within 10 % of the
teaching distance and bearing within 5 degrees, no wall hit) and wall hits with Wilson
95 % intervals, median final distance and bearing errors, mean path length.

The tasks (``--task``):

- ``positioning`` (the default): the positioning scenario's room and source; starts
  anywhere in the room, facing anywhere; RT60 0.3-0.9 s and SNR 15-25 dB drawn per
  episode.
- ``following``: the paper's following scenario (Fig. 7): the source walks 5 m across
  the room at 0.15 m/s from t = 5 s, then stands; starts within 2 m of its start, facing
  anywhere; the same RT60 and SNR draws. A moving source runs in the full mode only, so
  the search runs there too, and there is no fast-mode row.
- ``intermittent``: beyond the paper: a speaker talking half the time (silent before 1 s,
  then 1 s on and 1 s off) walks 5 m across the room at 0.1 m/s from t = 5 s
  (``intermittent-following``); the same starts and draws as ``following``, in the full
  mode. The learned policy and the two laws run without the scenario's activity detector
  and feed-forward (the batched law has neither: through the silences they servo on the
  noise). A last row runs the scenario's own servo, with both, in the scalar world
  (``SimulatedWorld`` and ``Servo``, the gated source, ``--jobs`` processes) on the same
  episodes, from the same acoustic streams and with the same E*: what the project's
  hand-made answer to the silences does. After the table, how each batched controller
  moves while the source sounds and in its silences.

The table also gives each controller's mean tracking error: |distance - d*| averaged over
each episode's steps, then over the episodes.

    python benchmarks/learned_vs_analytic.py [--task positioning] [--iterations 8]
        [--population 24] [--episodes 24] [--held-out 512] [--threads 1] [--jobs 2]
        [--out table.md]
"""

from __future__ import annotations

import argparse
import math
import os
import time
from typing import NamedTuple

import numba
import numpy as np
from joblib import Parallel, delayed

from auralservo.batched import PAPERS_LAW, BatchedServo, BatchedWorld
from auralservo.batched.episodes import scenario_for
from auralservo.experiments.build import ScenarioBuild
from auralservo.experiments.schema import load_scenario
from auralservo.experiments.sweep import wilson_interval
from auralservo.gym import AuralServoVectorEnv, cem
from auralservo.loop import drive
from auralservo.simulation.results import BEARING_TOL_DEG, DISTANCE_TOL

ACOUSTICS = {"rt60": (0.3, 0.9), "snr_db": (15.0, 25.0)}


class Task(NamedTuple):
    scenario: str
    ranges: dict
    train_mode: str  # where the search and the fit run
    words: str  # the table's description of the episodes
    spread: float  # the search's first spread
    overrides: dict | None = None  # the scenario as the batched law and the policy run it
    servo_row: bool = False  # also the scenario's own servo, in the scalar world



TASKS = {
    "positioning": Task(
        "paper-positioning",
        {"start_x": (2.0, 7.5), "start_y": (0.7, 5.3), "start_theta": (-math.pi, math.pi),
         **ACOUSTICS},  # fmt: skip
        "fast", "starts anywhere in the 8 x 6 m room facing anywhere", 0.5),
    "following": Task(
        "paper-following",
        {"start_x": (0.5, 3.0), "start_y": (1.5, 4.5), "start_theta": (-math.pi, math.pi),
         **ACOUSTICS},  # fmt: skip
        "full", "the source walking 5 m at 0.15 m/s from t = 5 s (paper-following), starts "
        "within 2 m of its start facing anywhere",
        # 0.5 found no candidate better than the start in 8 iterations (training score
        # 1.147 throughout); 0.2 raised it to 1.288 (README)
        0.2),
    "intermittent": Task(
        "intermittent-following",
        {"start_x": (0.5, 3.0), "start_y": (1.5, 4.5), "start_theta": (-math.pi, math.pi),
         **ACOUSTICS},  # fmt: skip
        "full", "a speaker talking 1 s on, 1 s off (silent before 1 s) walking 5 m at "
        "0.1 m/s from t = 5 s (intermittent-following), starts within 2 m of its start "
        "facing anywhere", 0.2, PAPERS_LAW, True),
}


def scenario(task: Task):
    """The task's scenario as the batched law and the learned policy run it."""
    return load_scenario(task.scenario).with_overrides(**(task.overrides or {}))


def draw_episodes(task: Task, n: int, seed: int):
    """``n`` episodes drawn from the ranges (robot i's first episode of a world seeded so)."""
    world = BatchedWorld(scenario(task), n, ranges=task.ranges, mode=task.train_mode)
    world.reset(seed)
    return list(world.episodes)


def env(task: Task, n: int, mode: str) -> AuralServoVectorEnv:
    return AuralServoVectorEnv(n, scenario(task), ranges=task.ranges, mode=mode,
                               include_command=True)  # fmt: skip


def analytic(task: Task, venv: AuralServoVectorEnv, ild: str):
    sc = scenario(task).with_overrides(**{"servo.ild": ild})
    law = BatchedServo(ScenarioBuild(sc).servo())
    return lambda obs, alive: law.commands(venv.world.energies, venv.world.desired_energy)


def learned(venv: AuralServoVectorEnv, theta: np.ndarray):
    policy = cem.MirrorPolicy(venv.num_envs, venv.limits)
    return lambda obs, alive: policy.act(theta, obs)


def _servo_episode(sc, ep, stream: np.random.SeedSequence, e_star: float, d_star: float,
                   seed: int) -> tuple[float, float, bool, float, float]:
    """One episode of the scenario's own servo in the scalar world: the noise floor
    learned at the teaching pose with the source silent, then taught E* (the batched
    world's) and rho* = 1 as a run teaches them (so that, as in a run, the run's first
    silences replace the teaching's floor), the run's listener (the gate) on the acoustic
    stream ``stream``. (final distance,
    bearing, wall hit, path length, tracking error), measured as :func:`cem.rollout` does:
    after each step, to the microphones' midpoint."""
    build = ScenarioBuild(scenario_for(sc, ep))
    servo = build.servo()
    if servo.config.activity is not None:
        build.teach_noise(servo, build.listener(silent=True), np.random.default_rng(seed))
    servo.teach(left=e_star, right=e_star, rho=1.0)
    world = build.world(build.listener(gated=True))
    copy = np.random.SeedSequence(stream.entropy, spawn_key=stream.spawn_key,
                                  pool_size=stream.pool_size)  # fmt: skip
    run = drive(servo, world, seed=np.random.default_rng(copy))
    traj = build.source.trajectory
    pose = np.vstack([run.pose[1:], world.pose[None]])  # after each step
    src = np.vstack([run.source[1:], np.asarray(traj.position(world.time))[None, :2]])
    off = world.mics.offset
    mid = pose[:, :2] + off * np.column_stack([np.cos(pose[:, 2]), np.sin(pose[:, 2])])
    rel = src - mid
    dist = np.hypot(rel[:, 0], rel[:, 1])
    b = np.arctan2(rel[-1, 1], rel[-1, 0]) - pose[-1, 2]
    path = float(np.sum(np.hypot(*np.diff(np.vstack([run.pose[:1, :2], pose[:, :2]]),
                                         axis=0).T)))  # fmt: skip
    return (float(dist[-1]), float(np.arctan2(np.sin(b), np.cos(b))),
            run.outcome.kind == "collision", path, float(np.mean(np.abs(dist - d_star))))


def scalar_servo(sc, venv: AuralServoVectorEnv, episodes, seed: int, jobs: int
                 ) -> dict[str, np.ndarray]:  # fmt: skip
    """The servo of the scenario ``sc`` on ``episodes`` in the scalar world, each from the
    acoustic stream and with the E* that :func:`cem.rollout` gives its robot. (With the
    paper's law it gives the batched rollout's figures: the worlds are the same.)"""
    cem.start_episodes(venv, episodes, seed)  # as rollout starts them
    streams = list(venv.world.acoustic_seeds)
    e_star = venv.world.desired_energy.tolist()
    d_star = venv.desired_distance
    out = Parallel(n_jobs=jobs)(
        delayed(_servo_episode)(sc, ep, streams[i], e_star[i], d_star, seed + i)
        for i, ep in enumerate(episodes)
    )
    d, b, wall, path, tracking = (np.array(v) for v in zip(*out))
    return {"distance": d, "bearing": b, "wall": wall.astype(bool), "path": path,
            "return": np.full(d.size, np.nan), "tracking": tracking}


def motion_by_gate(venv: AuralServoVectorEnv, controller, episodes, seed: int
                   ) -> dict[bool, tuple[float, float, float]]:  # fmt: skip
    """How a controller moves while a gated source sounds (True) and in its silences
    (False): the mean |u| (m/s), the mean |omega| (rad/s) and the share of commands with
    |u| above half the speed limit, over the robots still in their episodes, the same
    episodes and streams as :func:`cem.rollout` (all robots start together, so step k's
    window is the gate's k-th for every robot alive)."""
    obs = cem.start_episodes(venv, episodes, seed)
    alive = np.ones(venv.num_envs, dtype=bool)
    sounding = venv.world.source_sounding
    u, w = {True: [], False: []}, {True: [], False: []}
    k = 0
    while alive.any():
        cmd = controller(obs, alive)
        on = bool(sounding[k])
        u[on].append(np.abs(cmd[alive, 0]))
        w[on].append(np.abs(cmd[alive, 1]))
        obs, _, terminated, truncated, _ = venv.step(cmd)
        alive &= ~(terminated | truncated)
        k += 1
    half = 0.5 * venv.limits[0]
    return {on: (float(np.concatenate(u[on]).mean()), float(np.concatenate(w[on]).mean()),
                 float(np.mean(np.concatenate(u[on]) > half)))
            for on in (True, False) if u[on]}  # fmt: skip


def source_behind(episodes, offset: float) -> np.ndarray:
    """Whether each episode starts with its source behind the robot: its bearing from the
    microphones' midpoint more than 90 degrees off the heading."""
    start = np.array([ep.start for ep in episodes], dtype=float)
    src = np.array([ep.source for ep in episodes], dtype=float)
    th = start[:, 2]
    mx, my = start[:, 0] + offset * np.cos(th), start[:, 1] + offset * np.sin(th)
    b = np.arctan2(src[:, 1] - my, src[:, 0] - mx) - th
    return np.abs(np.arctan2(np.sin(b), np.cos(b))) > math.pi / 2


def row(name: str, run: dict, d_star: float, behind: np.ndarray) -> str:
    n = run["wall"].size
    d_err = np.abs(run["distance"] - d_star)
    b_err = np.degrees(np.abs(run["bearing"]))
    ok = (~run["wall"]) & (d_err <= DISTANCE_TOL * d_star) & (b_err <= BEARING_TOL_DEG)
    k, w = int(ok.sum()), int(run["wall"].sum())
    (slo, shi), (wlo, whi) = wilson_interval(k, n), wilson_interval(w, n)
    return (f"| {name} | {k / n:.1%} ({slo:.1%}-{shi:.1%}) | {w / n:.1%} ({wlo:.1%}-{whi:.1%}) "
            f"| {run['wall'][behind].mean():.1%} / {run['wall'][~behind].mean():.1%} "
            f"| {np.median(d_err):.3f} | {np.median(b_err):.1f} | {run['path'].mean():.2f} "
            f"| {np.mean(run['tracking']):.3f} | {_mean_or_dash(run['return'])} |")


def _mean_or_dash(values: np.ndarray) -> str:
    """The mean to two decimals, or a dash where there is none (the scalar world's row
    has no environment return)."""
    return "-" if np.isnan(values).all() else f"{values.mean():.2f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", choices=sorted(TASKS), default="positioning")
    ap.add_argument("--iterations", type=int, default=8)
    ap.add_argument("--population", type=int, default=24)
    ap.add_argument("--episodes", type=int, default=24, help="training episodes per candidate")
    ap.add_argument("--fit-episodes", type=int, default=128,
                    help="episodes of the log-ILD law the start is fitted on")
    ap.add_argument("--held-out", type=int, default=512, help="evaluation episodes")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=1, help="numba threads")
    ap.add_argument("--jobs", type=int, default=2,
                    help="processes for the scalar world's row (the intermittent task)")
    ap.add_argument("--objective", choices=("success", "return"), default="success",
                    help="the search's score: the success criterion, or the environment's "
                         "return")  # fmt: skip
    ap.add_argument("--start", choices=("law", "zero"), default="law",
                    help="the search's first mean: the fit to the log-ILD law, or zeros")
    ap.add_argument("--spread", type=float, default=None,
                    help="the search's first spread (the task's: 0.5 positioning, 0.2 "
                         "following)")  # fmt: skip
    ap.add_argument("--out", help="also write the table to this Markdown file")
    args = ap.parse_args()
    task = TASKS[args.task]
    mode = task.train_mode
    if args.spread is None:
        args.spread = task.spread
    numba.set_num_threads(args.threads)
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    train_eps = draw_episodes(task, args.episodes, args.seed)
    fit_eps = draw_episodes(task, args.fit_episodes, args.seed + 500)
    fit = cem.fit_to_law(env(task, args.fit_episodes, mode), fit_eps, args.seed + 500)
    t_fit = time.perf_counter() - t0
    print(f"fitted to the log-ILD law on {args.fit_episodes} episodes in {t_fit:.0f} s: "
          f"{np.array2string(fit, precision=3)}")
    start = fit if args.start == "law" else np.zeros(cem.N_PARAMS)
    venv = env(task, args.population * args.episodes, mode)
    t1 = time.perf_counter()
    res = cem.train(venv, train_eps, iterations=args.iterations, population=args.population,
                    seed=args.seed, start=start, spread=args.spread,
                    objective=args.objective, log=print)  # fmt: skip
    t_train = time.perf_counter() - t1
    print(f"trained in {t_train:.0f} s ({args.threads} thread(s), load average "
          f"{load0:.1f} -> {os.getloadavg()[0]:.1f}); training score {res.start_score:.3f} at "
          f"the start, {res.score:.3f} at the end; parameters "
          f"{np.array2string(res.theta, precision=3)}")  # fmt: skip

    held = draw_episodes(task, args.held_out, args.seed + 1000)
    full = env(task, args.held_out, "full")
    d_star = full.desired_distance
    behind = source_behind(held, full.world.mics.offset)
    rows = [("learned (CEM), full model", full, learned(full, res.theta))]
    if mode == "fast":
        fast = env(task, args.held_out, "fast")
        rows.append(("learned (CEM), fast mode", fast, learned(fast, res.theta)))
    rows += [
        ("the policy fitted to the log-ILD law (the default start), full model", full,
         learned(full, fit)),
        ("paper's law (rho), full model", full, analytic(task, full, "ratio")),
        ("log-ILD law (ln rho), full model", full, analytic(task, full, "log")),
    ]
    if task.servo_row:
        rows.append(("the scenario's servo (activity detector, feed-forward), scalar world",
                     full, lambda *_: scalar_servo(load_scenario(task.scenario), full, held,
                                                   args.seed + 1000, args.jobs)))  # fmt: skip
    lines = [
        f"Held-out: {args.held_out} episodes (seed {args.seed + 1000}); the fit: "
        f"{args.fit_episodes} episodes (seed {args.seed + 500}); training: "
        f"{args.episodes} episodes (seed {args.seed}), {args.population} candidates x "
        f"{args.iterations} iterations, objective {args.objective}, start {args.start}, "
        f"spread {args.spread}, search in the {mode} mode, "
        f"{t_fit + t_train:.0f} s; task {args.task}: {task.words}, RT60 0.3-0.9 s, SNR "
        f"15-25 dB. Success and wall hits with Wilson 95 % intervals; {int(behind.sum())} "
        f"of the episodes start with the source behind the robot (more than 90 degrees off "
        f"its heading).",
        "",
        "| controller | success | wall hits | wall hits, source behind / ahead at the start "
        "| median final distance error (m) | median final bearing error (deg) | mean path "
        "length (m) | mean tracking error (m) | mean return |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, venv_eval, controller in rows:
        t = time.perf_counter()
        if name.endswith("scalar world"):
            run = controller()
        else:
            run = cem.rollout(venv_eval, controller, held, args.seed + 1000)
        lines.append(row(name, run, d_star, behind))
        print(f"{name}: {time.perf_counter() - t:.0f} s")
    if full.world.gated:
        lines.append("")
        lines.append("How each batched controller moves while the source sounds and in its "
                     "silences (the same episodes): mean |u|, mean |omega|, the share of "
                     "commands with |u| above half the speed limit.")
        lines.append("")
        for name, venv_eval, controller in rows:
            if name.endswith("scalar world"):
                continue
            m = motion_by_gate(venv_eval, controller, held, args.seed + 1000)
            lines.append(f"- {name}: " + "; ".join(
                f"{'sounding' if on else 'silent'} {v[0]:.3f} m/s, {v[1]:.3f} rad/s, "
                f"{v[2]:.1%}" for on, v in sorted(m.items(), reverse=True)))
    lines.append("")
    lines.append(f"load average {load0:.1f} at the start, {os.getloadavg()[0]:.1f} at the end")
    table = "\n".join(lines)
    print(table)
    if args.out:
        with open(args.out, "w") as f:
            f.write(table + "\n")


if __name__ == "__main__":
    main()
