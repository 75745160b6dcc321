"""A policy learned by the cross-entropy method against the paper's law and the log-ILD law.

The policy is linear in the features the robot measures and its last command, squashed
into the limits: ``u = u_max tanh(w_u . phi)``, ``omega = omega_max tanh(w_w . phi)`` with
``phi = (ln rho, ln(E / E*), u_prev / u_max, omega_prev / omega_max, 1)``: ten numbers (the
last command is the policy's only memory). The cross-entropy method (NumPy only) samples
a population of parameter vectors from a Gaussian, scores each on the same training
episodes of the vector environment (the batched world in its fast mode; the return of
:mod:`auralservo.gym.spaces`; the same episodes and deviates at every iteration), and
refits the Gaussian to the best eighth (smoothed, with a noise floor).

Then the learned policy, the paper's law (s = rho) and the log-ILD law (s = ln rho) run
on the same held-out episodes (other seeds) in the full model, and the script prints a
table: success rate (final distance within 10 % of the teaching distance and bearing
within 5 degrees), wall hits, median final distance and bearing errors, mean path length.

The task: the positioning scenario's room and source; starts anywhere in the room, facing
anywhere; RT60 0.3-0.9 s and SNR 15-25 dB drawn per episode.

    python benchmarks/learned_vs_analytic.py [--iterations 20] [--out table.md]
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from auralservo.batched import RUNNING, BatchedServo, BatchedWorld
from auralservo.experiments.build import ScenarioBuild
from auralservo.experiments.schema import load_scenario
from auralservo.gym import AuralServoVectorEnv
from auralservo.simulation.results import BEARING_TOL_DEG, DISTANCE_TOL

SCENARIO = "paper-positioning"
RANGES = {"start_x": (2.0, 7.5), "start_y": (0.7, 5.3), "start_theta": (-math.pi, math.pi),
          "rt60": (0.3, 0.9), "snr_db": (15.0, 25.0)}  # fmt: skip
N_FEATURES = 5
#: The cross-entropy method's refit: weight of the new elite's mean and spread, and the
#: spread added at each iteration.
SMOOTHING = 0.7
NOISE_FLOOR = 0.05
N_PARAMS = 2 * N_FEATURES


def features(obs: np.ndarray, limits: tuple[float, float]) -> np.ndarray:
    """phi per robot, from observations with the last command (``include_command``)."""
    ln_e = np.log(np.maximum(obs[:, 1], 1e-9))
    return np.column_stack([obs[:, 0], ln_e, obs[:, 2] / limits[0], obs[:, 3] / limits[1],
                            np.ones(obs.shape[0])])  # fmt: skip


def policy(theta: np.ndarray, obs: np.ndarray, limits: tuple[float, float]) -> np.ndarray:
    """(n, 2) commands for per-robot parameters ``theta`` (n, 10)."""
    phi = features(obs, limits)
    w = theta.reshape(-1, 2, N_FEATURES)
    z = np.einsum("nij,nj->ni", w, phi)
    return np.tanh(z) * np.array(limits)


def train(iterations: int, population: int, episodes: int, seed: int, log) -> np.ndarray:
    """The cross-entropy method on the vector environment (fast mode); the mean found."""
    n = population * episodes
    env = AuralServoVectorEnv(n, SCENARIO, ranges=RANGES, mode="fast", include_command=True)
    rng = np.random.default_rng(seed)
    mean = np.zeros(N_PARAMS)
    std = np.full(N_PARAMS, 2.0)
    elite = max(2, population // 8)
    for it in range(iterations):
        t0 = time.perf_counter()
        cand = mean + std * rng.standard_normal((population, N_PARAMS))
        cand[0] = mean  # keep the current mean in the population
        theta = np.repeat(cand, episodes, axis=0)  # robot k: candidate k // episodes
        obs, _ = env.reset(seed=seed)
        # the same training episodes for every candidate: copy episodes 0..E-1 to all
        eps = [env.world.episodes[k] for k in range(episodes)]
        env.world.reset_robots(np.arange(n), eps * population)
        obs = env._observe()
        total = np.zeros(n)
        alive = np.ones(n, dtype=bool)
        steps = 0
        while alive.any():
            obs, r, term, trunc, _ = env.step(policy(theta, obs, env.limits))
            total += np.where(alive, r, 0.0)
            alive &= ~(term | trunc)
            steps += 1
        score = total.reshape(population, episodes).mean(axis=1)
        best = np.argsort(score)[::-1][:elite]
        # a smoothed refit with a noise floor, so that the search does not collapse early
        mean = SMOOTHING * cand[best].mean(axis=0) + (1.0 - SMOOTHING) * mean
        std = SMOOTHING * cand[best].std(axis=0) + (1.0 - SMOOTHING) * std + NOISE_FLOOR
        log(f"iteration {it + 1:2d}: best return {score[best[0]]:8.3f}, elite mean "
            f"{score[best].mean():8.3f}, {n * steps / (time.perf_counter() - t0):,.0f} "
            f"robot-steps/s")  # fmt: skip
    return mean


def evaluate(controller, episodes: int, seed: int) -> dict[str, float]:
    """Run ``controller(world) -> commands`` on held-out episodes in the full model."""
    sc = load_scenario(SCENARIO)
    world = BatchedWorld(sc, episodes, ranges=RANGES, mode="full")
    world.reset(seed)
    d_star = world.teach_distance
    ended = np.zeros(episodes, dtype=bool)
    final_d = np.zeros(episodes)
    final_b = np.zeros(episodes)
    wall = np.zeros(episodes, dtype=bool)
    path = np.zeros(episodes)
    while not ended.all():
        before = world.pose[:, :2].copy()
        st = world.step(controller(world))
        path += np.where(ended, 0.0, np.hypot(*(world.pose[:, :2] - before).T))
        new = (st.status != RUNNING) & ~ended
        if new.any():
            t = world.truth()
            final_d[new] = t["distance"][new]
            final_b[new] = np.degrees(np.abs(t["bearing"][new]))
            wall[new] = st.terminated[new]
            ended |= new
    ok = (~wall) & (np.abs(final_d - d_star) <= DISTANCE_TOL * d_star)
    ok &= final_b <= BEARING_TOL_DEG
    return {"success": ok.mean(), "walls": wall.mean(),
            "dist_err": float(np.median(np.abs(final_d - d_star))),
            "bearing_err": float(np.median(final_b)), "path": float(path.mean())}  # fmt: skip


def analytic(ild: str):
    sc = load_scenario(SCENARIO).with_overrides(**{"servo.ild": ild})
    law = BatchedServo(ScenarioBuild(sc).servo())
    return lambda world: law.commands(world.energies, world.desired_energy)


def learned(theta: np.ndarray):
    from auralservo.gym import spaces as sp

    cfg = sp.ObservationConfig(include_command=True)
    sc = load_scenario(SCENARIO)
    limits = (sc["servo"]["linear_limit"], sc["servo"]["angular_limit"])
    last: list[np.ndarray] = []

    def run(world):
        if not last:
            last.append(np.zeros((world.n, 2)))
        obs = sp.observe(cfg, world.energies, world.desired_energy, last[0], None)
        obs = np.nan_to_num(obs)
        last[0] = policy(np.tile(theta, (world.n, 1)), obs, limits)
        return last[0]

    return run


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--iterations", type=int, default=40)
    ap.add_argument("--population", type=int, default=48)
    ap.add_argument("--episodes", type=int, default=16, help="training episodes per candidate")
    ap.add_argument("--held-out", type=int, default=512, help="evaluation episodes")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", help="also write the table to this Markdown file")
    args = ap.parse_args()
    t0 = time.perf_counter()
    theta = train(args.iterations, args.population, args.episodes, args.seed, print)
    print(f"trained in {time.perf_counter() - t0:.0f} s; policy parameters "
          f"{np.array2string(theta, precision=3)}")  # fmt: skip
    rows = [("learned (CEM, linear in features + last command)", learned(theta)),
            ("paper's law (rho)", analytic("ratio")),
            ("log-ILD law (ln rho)", analytic("log"))]  # fmt: skip
    lines = [
        f"Held-out: {args.held_out} episodes (seed {args.seed + 1000}), full model; "
        f"starts anywhere in the 8 x 6 m room facing anywhere, RT60 0.3-0.9 s, "
        f"SNR 15-25 dB.",
        "",
        "| controller | success | wall hits | median final distance error (m) | "
        "median final bearing error (deg) | mean path length (m) |",
        "|---|---|---|---|---|---|",
    ]
    for name, controller in rows:
        r = evaluate(controller, args.held_out, args.seed + 1000)
        lines.append(f"| {name} | {r['success']:.1%} | {r['walls']:.1%} | {r['dist_err']:.3f} |"
                     f" {r['bearing_err']:.1f} | {r['path']:.2f} |")  # fmt: skip
    table = "\n".join(lines)
    print(table)
    if args.out:
        with open(args.out, "w") as f:
            f.write(table + "\n")


if __name__ == "__main__":
    main()
