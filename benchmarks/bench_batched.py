"""Throughput of the batched world with the batched law, beside the scalar world.

Prints robot-steps per second (one robot-step = the batched law's command plus one step
of the world: the arc, the walls and one window heard) for N = 1, 64, 1024 and 4096
robots, in the full and the fast mode, with 1 and 2 numba threads, and the scalar
``SimulatedWorld`` + ``Servo`` through ``drive`` in the same run. The scene is the
positioning scenario's room (8 x 6 x 3 m, RT60 0.58 s, image order 3 and the diffuse
tail, a loudspeaker source), starts drawn in front of the source so that most episodes
run their 800 steps. Medians of 3 repeats; ended robots are reset outside the timing,
and the cost of a new episode is printed apart.

It also times two floors in the same run: a minimal kernel with the irreducible work of
the image sums (63 images x 2 microphones: a square root and a division each, summed),
and the same loop with the fast mode's kernel-energy polynomial; each mode is reported as
a multiple of the first. The load average is printed: the figures are this machine's
at that load.

    python benchmarks/bench_batched.py [--quick]
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import time

import numba
import numpy as np
from numba import njit, prange

from auralservo.batched import RUNNING, BatchedServo, BatchedWorld
from auralservo.batched import _kernels as bk
from auralservo.experiments.build import ScenarioBuild
from auralservo.experiments.schema import load_scenario
from auralservo.loop import drive

SCENARIO = "paper-positioning"
RANGES = {"start_x": (3.5, 6.5), "start_y": (1.5, 4.5), "start_theta": (2.6, 3.7)}
SIZES = (1, 64, 1024, 4096)


def scalar_steps_per_second(repeats: int) -> float:
    sc = load_scenario(SCENARIO).with_overrides(engine="energy")
    build = ScenarioBuild(sc)
    rates = []
    for r in range(repeats):
        servo = build.servo()
        listener = build.listener()
        desired = float(np.mean(listener.expected(*build.teach_geometry())))
        servo.set_desired(rho=1.0, energy=desired)
        world = build.world(listener)
        t = time.perf_counter()
        run = drive(servo, world, seed=r)
        rates.append(len(run.t) / (time.perf_counter() - t))
    return statistics.median(rates)


def reset_cost(mode: str, n: int = 256) -> float:
    """Seconds per robot of a new episode (its draw, noise floor, E*, fast-mode table)."""
    world = BatchedWorld(load_scenario(SCENARIO), n, ranges=RANGES, mode=mode)
    world.reset(0)
    t = time.perf_counter()
    world.reset_robots(np.arange(n))
    return (time.perf_counter() - t) / n


def batched_rate(world: BatchedWorld, law: BatchedServo, steps: int, repeats: int) -> float:
    cmd = np.zeros((world.n, 2))
    rates = []
    for _ in range(repeats):
        done = np.flatnonzero(world.status != RUNNING)
        if done.size:
            world.reset_robots(done)
        stepped = 0
        elapsed = 0.0
        for _ in range(steps):
            running = int(np.count_nonzero(world.status == RUNNING))
            t = time.perf_counter()
            law.commands(world.energies, world.desired_energy, out=cmd)
            world.step(cmd)
            elapsed += time.perf_counter() - t
            stepped += running
            done = np.flatnonzero(world.status != RUNNING)
            if done.size:
                world.reset_robots(done)  # not timed
        rates.append(stepped / elapsed)
    return statistics.median(rates)


@njit(cache=True, parallel=True, fastmath={"reassoc", "contract"})
def _floor_kernel(pos, img, out):  # pragma: no cover - compiled
    """The image sums' irreducible work: per robot, 2 mics x 63 images, sqrt + division."""
    for i in prange(pos.shape[0]):
        for m in range(2):
            ax, ay, az = pos[i, 3 * m], pos[i, 3 * m + 1], pos[i, 3 * m + 2]
            acc = 0.0
            for j in range(img.shape[1]):
                dx = ax - img[0, j]
                dy = ay - img[1, j]
                dz = az - img[2, j]
                d = math.sqrt(dx * dx + dy * dy + dz * dz)
                acc += img[3, j] / d
            out[i, m] = acc


@njit(cache=True, parallel=True)
def _poly_kernel(pos, imt, coef, out):  # pragma: no cover - compiled
    """The fast mode's image sum alone (``_image_sum``, with an air table), per robot."""
    air = np.ones(2)
    n_chunks = (pos.shape[0] + bk.CHUNK - 1) // bk.CHUNK
    for ch in prange(n_chunks):
        amp = np.empty(2 * imt.shape[1])
        tim = np.empty(2 * imt.shape[1])
        for i in range(ch * bk.CHUNK, min(pos.shape[0], (ch + 1) * bk.CHUNK)):
            for m in range(2):
                out[i, m] = bk._image_sum(2.0, 3.0, 0.4, pos[i, 3 * m], pos[i, 3 * m + 1],
                                          pos[i, 3 * m + 2], imt, 0.0, 1e-4, 140.0, True, 0.6,
                                          0.4, 1.0, 0.0, 0.0, coef, air, 0.25, amp,
                                          tim)  # fmt: skip


def floors(n: int, repeats: int) -> tuple[float, float]:
    rng = np.random.default_rng(0)
    pos = rng.uniform(0.5, 2.5, size=(n, 6))
    img = rng.uniform(-10, 10, size=(4, 63))
    img[3] = 1.0
    imt = np.ascontiguousarray(rng.uniform(-1, 1, size=(7, 63)))
    coef = np.zeros(9)
    coef[-1] = 1.0
    out = np.zeros((n, 2))
    res = []
    for f, args in ((_floor_kernel, (pos, img, out)), (_poly_kernel, (pos, imt, coef, out))):
        f(*args)
        times = []
        for _ in range(repeats):
            t = time.perf_counter()
            for _ in range(20):
                f(*args)
            times.append((time.perf_counter() - t) / 20 / n)
        res.append(statistics.median(times))
    return res[0], res[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer steps and repeats")
    args = ap.parse_args()
    repeats = 1 if args.quick else 3
    print(f"numba {numba.__version__}, threading layer requested "
          f"{numba.config.THREADING_LAYER}, OMP_WAIT_POLICY={os.environ.get('OMP_WAIT_POLICY')}, "
          f"cores {os.cpu_count()}, load average {os.getloadavg()[0]:.2f}")  # fmt: skip
    sc = load_scenario(SCENARIO)
    law = None
    scalar = scalar_steps_per_second(repeats)
    print(f"scalar SimulatedWorld + Servo (drive, energy engine): {scalar:,.0f} steps/s")
    rows = []
    for threads in (1, 2):
        numba.set_num_threads(threads)
        for mode in ("full", "fast"):
            for n in SIZES:
                world = BatchedWorld(sc, n, ranges=RANGES, mode=mode)
                world.reset(n)
                if law is None:
                    servo = ScenarioBuild(world.scenario).servo()
                    law = BatchedServo(servo)
                steps = max(10, min(200, (100_000 if args.quick else 400_000) // n))
                batched_rate(world, law, 3, 1)  # warm: compile, first rooms
                rate = batched_rate(world, law, steps, repeats)
                rows.append((threads, mode, n, rate))
                print(f"threads {threads}  {mode:4s}  N = {n:5d}: {rate:12,.0f} robot-steps/s"
                      f"  ({rate / scalar:6.1f} x scalar, {1e9 / rate * threads:7.0f} ns x "
                      f"threads per robot-step)")  # fmt: skip
        floor_t, poly_t = floors(4096, repeats)
        print(f"threads {threads}  floor kernel (126 sqrt + div): {floor_t * 1e9:6.0f} ns/robot"
              f"; fast mode's image sum alone: {poly_t * 1e9:6.0f} ns/robot")  # fmt: skip
        for t_, mode, n, rate in rows:
            if t_ == threads and n == 4096:
                print(f"threads {threads}  {mode} at N = 4096: {1 / rate / floor_t:5.1f} x the "
                      f"floor kernel")  # fmt: skip
    for mode in ("full", "fast"):
        cost = reset_cost(mode)
        print(f"a new episode ({mode}): {cost * 1e6:,.0f} us per robot, not in the rates above;"
              f" over an 800-step episode {cost / 800 * 1e9:,.0f} ns per robot-step")  # fmt: skip
    print(f"threading layer used: {numba.threading_layer()}; "
          f"load average at the end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
