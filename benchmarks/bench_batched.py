"""Throughput of the batched world with the batched law, beside the scalar world.

Prints, in one run:

- robot-steps per second (one robot-step = the batched law's command plus one step of the
  world: the arc, the walls and one window heard) for N = 1, 64, 1024 and 4096 robots, in
  the full and the fast mode, with 1 and 2 numba threads, beside the scalar
  ``SimulatedWorld`` + ``Servo`` through ``drive``; each rate also as CPU time per
  robot-step (the process's CPU time over the timed calls: less sensitive to other work
  on the machine than the wall-clock rate, which is what the bars are stated in);
- the cost of each stage per robot-step at N = 4096 on one thread (compiled loops over the
  same robots' poses, thread CPU time): the geometry, the full model's statistics and its
  coherent pairs, the fast step's hearing (the gather of the reflection grids' values and
  inputs, then its vectorized pass), the relative covariance and the draw, the law, the
  unicycle and its wall check, and the Python and dispatch overhead of a batch step;
- the vector environment's step (made by ``gymnasium.make_vec``), N = 64 and 4096, one
  thread, both modes: a learner's loop without its policy, autoresets included;
- the limit estimates: for the full model, its image sums' irreducible arithmetic, 63
  images x 2 microphones, one square root and one division each (the rest of a
  robot-step is a few hundred flops of scalar code), timed as a vectorized float64
  kernel in the same run; for both modes, the memory traffic per robot-step (the
  per-robot arrays read and written once, and in the fast mode its relative-covariance
  table and the four cache lines of its reflection grid; the room tables are shared and
  stay in cache) against the streaming bandwidth measured by a copy. Each mode's CPU time
  per robot-step is printed as a multiple of them. Beside them, the time of one link of a
  dependent multiply-then-add chain: the machine's speed on serial code, for comparing the
  figures of two machines (the processor's name heads the output), and the second
  thread's speed-up on the floor's kernel (throughput-bound) and on such chains
  (latency-bound): about 2x on both when the two threads have a core each, well under 2x
  on the first when they share one.
The scene is the positioning scenario's room (8 x 6 x 3 m, RT60 0.58 s, image order 3 and
the diffuse tail, a loudspeaker source), starts drawn in front of the source so that most
episodes run their 800 steps. Medians of the repeats; ended robots are reset outside the
timing, and the cost of a new episode is printed apart. The load average is printed: the
figures are this machine's at that load.

    python benchmarks/bench_batched.py [--quick]
    python benchmarks/bench_batched.py --baseline REV [--rounds K] [--modes fast,full]
                                       [--threads T] [--n N]
    python benchmarks/bench_batched.py --baseline REV --in-process [--steps S] [--modes ...]
                                       [--threads T] [--n N]
    python benchmarks/bench_batched.py --reset [--baseline REV] [--rounds K]

``--baseline REV`` measures, instead, this tree against the revision ``REV`` (its ``src``
exported with ``git archive``) side by side: N = 4096 (``--n``), one thread
(``--threads``), each mode, in alternating child processes (``--rounds`` of each), and
prints the medians and their ratio with the load average: a before/after figure that
holds under load.
With ``--in-process`` both trees run in this process instead (``REV``'s package imported
as ``auralservo_baseline``), their worlds built from the same seed and stepped
alternately, ``--steps`` each, the order swapped every step: both see the machine's same
minutes, which on a shared machine change its speed by up to 1.5x from one process to
the next. It prints each tree's rate, its median step and the ratio of the total times.
``--modes env-full,env-fast`` compares the vector environment's step instead (made by
``gymnasium.make_vec``, its robots on a slow arc, autoresets included).
``--reset`` prints only the cost of a new episode per robot in each mode (256 robots,
one thread, wall and CPU time, medians of five resets in each of ``--rounds`` child
processes); with ``--baseline REV``, beside revision ``REV``'s, alternating, with the ratio.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

import numba
import numpy as np
from numba import njit, prange

from auralservo.acoustics import _energy_kernels as ek
from auralservo.batched import RUNNING, BatchedServo, BatchedWorld
from auralservo.batched import _kernels as bk
from auralservo.batched import _law_kernel as lk
from auralservo.experiments.build import ScenarioBuild
from auralservo.experiments.schema import load_scenario
from auralservo.loop import drive

try:  # the fast mode's step (the stage table's; a --baseline tree may predate it)
    from auralservo.batched import _fast_step as fk
except ImportError:  # pragma: no cover - only the --rate child of an older tree
    fk = None

SCENARIO = "paper-positioning"
RANGES = {"start_x": (3.5, 6.5), "start_y": (1.5, 4.5), "start_theta": (2.6, 3.7)}
SIZES = (1, 64, 1024, 4096)
#: A moving source (the full mode only): the following scenario with its source setting off
#: at once (the file's waits 5 s), its robots near the source's start.
FOLLOWING = "paper-following"
FOLLOWING_RANGES = {"start_x": (0.5, 3.0), "start_y": (1.5, 4.5), "start_theta": (-3.1, 3.1)}


def following_world(n: int) -> BatchedWorld:
    """``n`` robots following the moving source of :data:`FOLLOWING` (full mode)."""
    sc = load_scenario(FOLLOWING)
    walk = dict(sc["source"]["trajectory"], start_time=0.0)
    sc = sc.with_overrides(**{"source.trajectory": walk})
    return BatchedWorld(sc, n, ranges=FOLLOWING_RANGES, mode="full")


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


def reset_cost(mode: str, n: int = 256, repeats: int = 1) -> float:
    """Seconds per robot of a new episode (its draw, noise floor, E*, fast-mode table)."""
    return reset_costs(mode, n, repeats)[0]


def reset_costs(mode: str, n: int = 256, repeats: int = 5) -> tuple[float, float]:
    """(wall, CPU) seconds per robot of a new episode, the medians of ``repeats`` resets of
    all ``n`` robots (after one that builds the rooms and compiles)."""
    world = BatchedWorld(load_scenario(SCENARIO), n, ranges=RANGES, mode=mode)
    world.reset(0)
    walls, cpus = [], []
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        world.reset_robots(np.arange(n))
        walls.append((time.perf_counter() - t) / n)
        cpus.append((time.process_time() - c) / n)
    return statistics.median(walls), statistics.median(cpus)


def batched_rate(world: BatchedWorld, law: BatchedServo, steps: int, repeats: int
                 ) -> tuple[float, float]:  # fmt: skip
    """(robot-steps per second of wall time, CPU seconds per robot-step), medians."""
    cmd = np.zeros((world.n, 2))
    rates, cpus = [], []
    for _ in range(repeats):
        done = np.flatnonzero(world.status != RUNNING)
        if done.size:
            world.reset_robots(done)
        stepped = 0
        elapsed = 0.0
        cpu = 0.0
        for _ in range(steps):
            running = int(np.count_nonzero(world.status == RUNNING))
            t = time.perf_counter()
            c = time.process_time()
            law.commands(world.energies, world.desired_energy, out=cmd)
            world.step(cmd)
            cpu += time.process_time() - c
            elapsed += time.perf_counter() - t
            stepped += running
            done = np.flatnonzero(world.status != RUNNING)
            if done.size:
                world.reset_robots(done)  # not timed
        rates.append(stepped / elapsed)
        cpus.append(cpu / stepped)
    return statistics.median(rates), statistics.median(cpus)


# -- the stages, one at a time, over the robots' poses (one thread) ---------------------
# Compiled on each run, not cached on disk: they compile the engine's kernel in, and a
# disk cache would check only this file's stamp, so it could time an older kernel.
@njit
def _t_geometry(src, mics, par, reps):  # pragma: no cover - compiled
    s = 0.0
    for _ in range(reps):
        for i in range(mics.shape[0]):
            m = mics[i]
            g = ek.zone_geometry(src[i, 0], src[i, 1], src[i, 2], m[0], m[1], m[2], m[3], m[4],
                                 m[5], par[i])  # fmt: skip
            s += g[7] + g[16]
    return s


@njit
def _t_rows(mics, src, fxy, par, imt, acoef, inv_dmax, reps):  # pragma: no cover
    wk = np.empty((4, imt.shape[2]), dtype=np.float32)
    s = 0.0
    for _ in range(reps):
        for i in range(mics.shape[0]):
            m = mics[i]
            a, b = fk._image_rows(0, src[i, 0] - par[i, ek.P_OX], src[i, 1] - par[i, ek.P_OY],
                                  src[i, 2], m[0] - par[i, ek.P_OX], m[1] - par[i, ek.P_OY],
                                  m[2], m[3] - par[i, ek.P_OX], m[4] - par[i, ek.P_OY], m[5],
                                  imt, 0, 0.0, par[i, ek.P_MIND2], par[i, ek.P_SPM],
                                  par[i, ek.P_P], 1.0 - par[i, ek.P_P], fxy[i, 0], fxy[i, 1],
                                  acoef, inv_dmax, wk)  # fmt: skip
            s += a + b
    return s


@njit
def _t_hear(means, mics, height, source, fxy, room, rpar, noise, acoef, inv_dmax, imt, late_ea,
            grid, nx, ny, ginv, coh, pairs, npair, coef, kbar, halvings, reps
            ):  # fmt: skip  # pragma: no cover - compiled
    """The fast step's hearing over chunks: the gather (:func:`_fast_step._hear_gather`:
    the grids' values, the inputs), then (``means``) the vectorized pass."""
    n = mics.shape[0]
    sc = np.empty(fk.N_HEAR)
    res = np.zeros(3 * fk.CHUNK)
    idx = np.empty(fk.CHUNK, dtype=np.int64)
    mic = np.empty((4, fk.CHUNK))
    s = 0.0
    for _ in range(reps):
        for lo in range(0, n, fk.CHUNK):
            m = min(n, lo + fk.CHUNK) - lo
            for k in range(m):
                idx[k] = lo + k
                mic[0, k] = mics[lo + k, 0]
                mic[1, k] = mics[lo + k, 1]
                mic[2, k] = mics[lo + k, 3]
                mic[3, k] = mics[lo + k, 4]
            fk._hear_gather(m, idx, mic, height, source, fxy, room, rpar, noise, acoef, inv_dmax,
                            imt, late_ea, grid, nx, ny, ginv, coh, pairs, npair, coef, kbar,
                            sc)  # fmt: skip
            if means:
                fk._hear_means(m, sc, height, coef, halvings, res)
            s += res[0] + sc[0]
    return s


@njit
def _t_full(mics, src, fxy, par, air, coh, img, g, wbv, kern, order, reps
            ):  # fmt: skip  # pragma: no cover - compiled
    nf, ni = ek.scratch_sizes(img.shape[0], wbv.size)
    fs = np.empty(nf)
    iscr = np.empty(ni, dtype=np.int64)
    out = np.zeros(5)
    s = 0.0
    for _ in range(reps):
        for i in range(mics.shape[0]):
            m = mics[i]
            ek.zone_stats_into(src[i, 0], src[i, 1], src[i, 2], m[0], m[1], m[2], m[3], m[4],
                               m[5], fxy[i, 0], fxy[i, 1], 0.0, par[i], air, coh, img, g, wbv,
                               kern, out, fs, iscr, order[i])  # fmt: skip
            s += out[2]
    return s


@njit
def _t_coherent(amps, times, coh, coh_dx, order, reps):  # pragma: no cover - compiled
    n = amps.shape[2]
    cnt = np.empty(n + 1, dtype=np.int64)
    srt = np.empty(4 * n + 2)
    s = 0.0
    for _ in range(reps):
        for i in range(amps.shape[0]):
            c0, c1 = ek.coherent_sums(amps[i, 0], times[i, 0], amps[i, 1], times[i, 1], n, coh,
                                      coh_dx, order[i], cnt, srt)  # fmt: skip
            s += c0 + c1
    return s


@njit
def _t_draw(stats, rel_cov, normals, out, reps):  # pragma: no cover - compiled
    for _ in range(reps):
        for i in range(stats.shape[0]):
            st = stats[i]
            r0, r1, r2 = fk._relative_at(rel_cov, i, 0.5 * st[2] + 0.01)
            out[i, 0], out[i, 1] = bk._draw_fast(st[0], st[1], r0 * st[0] * st[0],
                                                 r1 * st[0] * st[1], r2 * st[1] * st[1],
                                                 normals[i, 0], normals[i, 1])  # fmt: skip


@njit
def _t_law(e, e_star, law, out, reps):  # pragma: no cover - compiled
    """The batched law as a batch step calls it (:func:`_law_kernel.law_serial`: staged
    over chunks for the paper's task)."""
    rho_star = np.ones(e.shape[0])
    for _ in range(reps):
        lk.law_serial(e, rho_star, e_star, law, out)


@njit
def _t_move(fast, cmd, pose, heading, geom, box, ring, room, energies, status, steps, reps):
    mic = np.empty((5, bk.CHUNK))
    n = pose.shape[0]
    for _ in range(reps):
        if fast:  # the fast step's stage: chunks, the heading's cosine and sine kept
            for lo in range(0, n, bk.CHUNK):
                fk._move_chunk(lo, min(n, lo + bk.CHUNK), cmd, 0.0, steps, pose, heading, geom,
                               box, room, status, mic)  # fmt: skip
        else:
            for i in range(n):
                bk._move(i, cmd, 0.0, steps, pose, geom, box, ring, room, energies, status)


def _cpu(f, *args, reps: int, n: int, repeats: int = 3, forget: np.ndarray | None = None
         ) -> float:  # fmt: skip
    """Thread CPU seconds per robot of ``f(*args, reps)``, best of ``repeats``. ``forget``:
    arrival-order caches emptied before each call (then one pass a call: every pose sorted
    from no order); else they stay, and from the first pass on they hold the pose's own
    order."""
    f(*args, 1)
    best = math.inf
    for _ in range(repeats):
        if forget is not None:
            forget[:, 0] = ek.NO_ORDER
        t = time.thread_time()
        f(*args, 1 if forget is not None else reps)
        best = min(best, time.thread_time() - t)
    return best / ((1 if forget is not None else reps) * n)


def stages(repeats: int) -> dict[str, float]:
    """Seconds per robot-step of each stage, N = 4096, one thread (module doc)."""
    n = 4096
    sc = load_scenario(SCENARIO)
    world = BatchedWorld(sc, n, ranges=RANGES, mode="fast")
    world.reset(0)
    t = world._tables()
    room = world._rooms[0]
    par = world.par
    mics = np.array([bk._mics(*p, *world._geom.tolist()) for p in world.pose.tolist()])
    src, fxy = world.source, world._fxy
    out: dict[str, float] = {}
    out["geometry (zone_geometry)"] = _cpu(_t_geometry, src, mics, par, reps=40, n=n,
                                           repeats=repeats)  # fmt: skip
    wk_all = np.zeros((n, 4, t.imt.shape[2]), dtype=np.float32)
    for i in range(n):  # the image rows of each robot, for the pairs alone
        m = mics[i]
        fk._image_rows(0, *(src[i, :2] - par[i, [ek.P_OX, ek.P_OY]]), src[i, 2],
                       *(m[:2] - par[i, [ek.P_OX, ek.P_OY]]), m[2],
                       *(m[3:5] - par[i, [ek.P_OX, ek.P_OY]]), m[5], t.imt[:1], 0, 0.0,
                       par[i, ek.P_MIND2], par[i, ek.P_SPM], par[i, ek.P_P],
                       1.0 - par[i, ek.P_P], *fxy[i], t.acoef[:1], t.inv_dmax[0],
                       wk_all[i])  # fmt: skip
    hear = (mics, world.mics.height, src, fxy, world.room, t.rpar, world._noise, t.acoef,
            t.inv_dmax, t.imt, t.late_ea, world._grid, *world._grid_shape, world._grid_inv,
            t.coh, t.pairs, t.npair, world._coef, world._kbar, t.halvings)  # fmt: skip
    gather = _cpu(_t_hear, False, *hear, reps=20, n=n, repeats=repeats)
    out["fast: hearing, gather (the grids' 2 x 4 values, the inputs)"] = gather
    out["fast: hearing, pass (direct paths, tail, means; vectorized)"] = (
        _cpu(_t_hear, True, *hear, reps=20, n=n, repeats=repeats) - gather)
    order = np.full((n, 2 * room.img.shape[0]), ek.NO_ORDER, dtype=np.int32)
    for keep, how in ((False, "no order kept"), (True, "the pose's own order kept")):
        out[f"full: statistics (zone_stats_into), {how}"] = _cpu(
            _t_full, mics, src, fxy, par, room.air, t.coh, room.img, room.g, room.wbv,
            world._kern, order, reps=2, n=n, repeats=repeats,
            forget=None if keep else order)  # fmt: skip
    n_img = room.img.shape[0]
    amps = np.zeros((n, 2, n_img))
    times = np.zeros((n, 2, n_img))
    for i in range(n):  # the full model's amplitudes and times: the fast rows, in float64
        for m in range(2):
            amps[i, m] = np.sqrt(wk_all[i, 2 * m, :n_img])  # the padding's zero rows left out
            times[i, m] = wk_all[i, 2 * m + 1, :n_img]
    for keep, how in ((False, "no order kept"), (True, "the pose's own order kept")):
        out[f"full: coherent pairs (coherent_sums, 2 mics), {how}"] = _cpu(
            _t_coherent, amps, times, t.coh, float(par[0, ek.P_COHDX]), order, reps=3, n=n,
            repeats=repeats, forget=None if keep else order)  # fmt: skip
    world.step(np.zeros((n, 2)))
    e = np.ascontiguousarray(world.energies)
    cmdo = np.zeros((n, 2))
    out["relative covariance + draw"] = _cpu(_t_draw, world.stats, world.rel_cov, world.normals,
                                             cmdo, reps=40, n=n, repeats=repeats)  # fmt: skip
    law = BatchedServo(ScenarioBuild(world.scenario).servo())
    out["law (law_serial, staged)"] = _cpu(_t_law, e, world.desired_energy, law.params, cmdo,
                                           reps=40, n=n, repeats=repeats)  # fmt: skip
    cmd = np.column_stack([np.full(n, 0.01), np.full(n, 0.3)])
    for fast in (False, True):
        name = "fast" if fast else "full"
        out[f"{name}: unicycle + walls"] = _cpu(
            _t_move, fast, cmd, world.pose.copy(), world._heading.copy(), world._geom, t.box,
            world._ring, world.room, world.energies.copy(), np.zeros(n, dtype=np.int64),
            np.zeros(n, dtype=np.int64), reps=40, n=n, repeats=repeats)  # fmt: skip
    # the Python and dispatch cost of one batch step (law + step), no robot running
    world.status[:] = 2
    small = np.zeros((n, 2))
    best = math.inf
    for _ in range(20):
        c = time.perf_counter()
        world.step(small)
        best = min(best, time.perf_counter() - c)
    out["Python + dispatch of world.step, none running (fast: + the unicycle)"] = best / n
    return out


@njit(error_model="numpy", fastmath={"reassoc", "contract"})
def _floor_rows(ax, ay, az, bx, by, bz, img):  # pragma: no cover - compiled
    """Both microphones' sums over 63 images of one square root and one division each:
    one loop, as the fast mode's image sum (the compiler vectorizes it)."""
    acc0 = img[3, 0] - img[3, 0]  # zero, in img's precision (the positions are in it too)
    acc1 = acc0
    for j in range(img.shape[1]):
        dx = ax - img[0, j]
        dy = ay - img[1, j]
        dz = az - img[2, j]
        acc0 += img[3, j] / np.sqrt(dx * dx + dy * dy + dz * dz)
        dx = bx - img[0, j]
        dy = by - img[1, j]
        dz = bz - img[2, j]
        acc1 += img[3, j] / np.sqrt(dx * dx + dy * dy + dz * dz)
    return acc0, acc1


@njit(inline="always")
def _floor_robot(i, pos, img, out):  # pragma: no cover - compiled
    """Robot ``i``'s image sums (:func:`_floor_rows`) into ``out[i]``."""
    a, b = _floor_rows(pos[i, 0], pos[i, 1], pos[i, 2], pos[i, 3], pos[i, 4], pos[i, 5], img)
    out[i, 0] = a
    out[i, 1] = b


@njit
def _floor_kernel(pos, img, out, reps):  # pragma: no cover - compiled
    """The image sums' irreducible work: per robot, 2 mics x 63 images, sqrt + division."""
    for _ in range(reps):
        for i in range(pos.shape[0]):
            _floor_robot(i, pos, img, out)


@njit(parallel=True)
def _floor_parallel(pos, img, out, reps):  # pragma: no cover - compiled
    """:func:`_floor_kernel` over the threads."""
    for _ in range(reps):
        for i in prange(pos.shape[0]):
            _floor_robot(i, pos, img, out)


def _floor_inputs(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The floor kernel's robots (two microphone positions each), 63 image points with
    unit weights and its output, seeded."""
    rng = np.random.default_rng(0)
    pos = rng.uniform(0.5, 2.5, size=(n, 6))
    img = rng.uniform(-10, 10, size=(4, 63))
    img[3] = 1.0
    return pos, img, np.zeros((n, 2))


def floors(n: int, repeats: int) -> float:
    """Thread CPU seconds per robot of the floor kernel in float64 (one thread, as the
    stages are timed)."""
    return _cpu(_floor_kernel, *_floor_inputs(n), reps=20, n=n, repeats=max(3, repeats))


@njit
def _chain(n):  # pragma: no cover - compiled
    x = 1.0
    for _ in range(n):
        x = x * 1.0000001 + 1e-9  # not contracted: a multiplication, then an addition
    return x


def latency(n: int = 50_000_000) -> float:
    """Thread CPU seconds per link of a dependent multiply-then-add chain, best of 3: the
    machine's speed on serial code (a link is 6-8 cycles on current x86 cores), a yardstick
    for comparing the figures of two machines."""
    _chain(10)
    best = math.inf
    for _ in range(3):
        t = time.thread_time()
        _chain(n)
        best = min(best, time.thread_time() - t)
    return best / n


@njit(parallel=True)
def _chains(x, n):  # pragma: no cover - compiled
    """:func:`_chain` once per entry of ``x``, over the threads."""
    for i in prange(x.size):
        x[i] = _chain(n)


def second_thread() -> tuple[float, float]:
    """The second thread's speed-up (wall time, 1 thread over 2) on the image sums' floor
    (vector square roots and divisions: throughput-bound) and on dependent multiply-add
    chains (latency-bound), best of 3 each. Two full cores give about 2x on both; two
    hyperthreads of one core share its vector and division units and give well under 2x
    on the first."""
    x = np.zeros(64)
    jobs = ((_floor_parallel, (*_floor_inputs(4096), 40)), (_chains, (x, 2_000_000)))
    before = numba.get_num_threads()
    gains = []
    for f, args in jobs:
        f(*args[:-1], 1)  # compile
        best = {}
        for threads in (1, 2, 1, 2, 1, 2):
            numba.set_num_threads(threads)
            t = time.perf_counter()
            f(*args)
            best[threads] = min(best.get(threads, math.inf), time.perf_counter() - t)
        gains.append(best[1] / best[2])
    numba.set_num_threads(before)
    return gains[0], gains[1]


def bandwidth() -> float:
    """Streaming bandwidth (bytes/s) of a 64 MB copy, read + write, best of 5."""
    a = np.ones(8 << 20)
    b = np.empty_like(a)
    best = math.inf
    for _ in range(5):
        t = time.perf_counter()
        np.copyto(b, a)
        best = min(best, time.perf_counter() - t)
    return 2 * a.nbytes / best


def bytes_per_robot_step(mode: str) -> int:
    """The per-robot arrays a step reads or writes (the room tables are shared)."""
    w = BatchedWorld(load_scenario(SCENARIO), 1, ranges=RANGES, mode=mode)
    per = [w.pose, w.source, w._fxy, w.room, w.par, w.stats, w.energies, w.status, w.steps,
           w.cursor]  # fmt: skip
    total = sum(a.nbytes for a in per) + 64  # + one cache line of the normal deviates
    total += 16 + 16  # the command in, the law's energies and E* in
    if mode == "fast":  # its relative-covariance table and its grid's cache lines read
        total += w.rel_cov.nbytes + 4 * 64
    return total


def env_rate(mode: str, n: int, steps: int = 60, repeats: int = 3) -> tuple[float, float]:
    """(robot-steps/s, CPU s per robot-step) of the vector environment's ``step`` (made by
    ``gymnasium.make_vec``, the batched world's ``mode``), medians of ``repeats`` runs of
    ``steps`` steps; every robot drives the same slow arc (0.1 m/s, 0.3 rad/s), so that
    the fast mode's robots cross new cells of their grids; episodes end and start again
    by the environment's autoreset, inside the timing."""
    import gymnasium

    import auralservo.gym  # noqa: F401  (registers the environment)

    env = gymnasium.make_vec("auralservo/AuralServo-v0", num_envs=n, scenario=SCENARIO,
                             ranges=RANGES, vectorization_mode="vector_entry_point",
                             mode=mode)  # fmt: skip
    env.reset(seed=0)
    action = np.tile(np.array([0.1, 0.3], dtype=np.float32), (n, 1))
    for _ in range(3):  # warm: compile
        env.step(action)
    rates, cpus = [], []
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        for _ in range(steps):
            env.step(action)
        rates.append(n * steps / (time.perf_counter() - t))
        cpus.append((time.process_time() - c) / (n * steps))
    return statistics.median(rates), statistics.median(cpus)


def one_rate(mode: str, threads: int, n: int) -> tuple[float, float]:
    """(robot-steps/s, CPU s per robot-step) of one mode, as in :func:`main` (quick);
    ``env-full`` and ``env-fast``: the vector environment's step (:func:`env_rate`)."""
    numba.set_num_threads(threads)
    if mode.startswith("env-"):
        return env_rate(mode[4:], n, steps=max(10, min(200, 100_000 // n)))
    world = BatchedWorld(load_scenario(SCENARIO), n, ranges=RANGES, mode=mode)
    world.reset(n)
    law = BatchedServo(ScenarioBuild(world.scenario).servo())
    budget = 100_000 if mode == "full" else 400_000
    steps = max(10, min(200, budget // n))
    batched_rate(world, law, 3, 1)  # warm: compile, first rooms
    return batched_rate(world, law, steps, 3)


def _export_src(rev: str, tmp: str) -> Path:
    """Revision ``rev``'s ``src`` directory, exported to ``tmp`` with ``git archive``."""
    repo = Path(__file__).resolve().parents[1]
    blob = subprocess.run(["git", "-C", str(repo), "archive", rev, "src"], check=True,
                          capture_output=True).stdout  # fmt: skip
    tar = Path(tmp) / "src.tar"
    tar.write_bytes(blob)
    with tarfile.open(tar) as tf:
        tf.extractall(tmp, filter="data")
    return Path(tmp) / "src"


def _baseline_tree(rev: str, tmp: str) -> dict[str, str]:
    """``{label: src directory}`` of this tree and of revision ``rev`` exported to ``tmp``."""
    here = Path(__file__).resolve().parents[1] / "src"
    return {"this tree": str(here), f"baseline {rev}": str(_export_src(rev, tmp))}


def _child(path: str, *args: str) -> list[float]:
    """The last line of this script run with ``args`` on the tree ``path`` (JSON)."""
    env = dict(os.environ, PYTHONPATH=path)
    out = subprocess.run([sys.executable, str(Path(__file__).resolve()), *args], check=True,
                         capture_output=True, text=True, env=env).stdout  # fmt: skip
    return json.loads(out.strip().splitlines()[-1])


def reset_report(rev: str | None, rounds: int, modes: list[str]) -> None:
    """The cost of a new episode per robot in each mode (:func:`reset_costs`, 256 robots,
    one numba thread); with ``rev``, beside revision ``rev``'s in alternating child
    processes, with the ratio."""
    print(f"a new episode, 256 robots, one thread; load average {os.getloadavg()[0]:.2f}")
    with tempfile.TemporaryDirectory() as tmp:
        here = {"this tree": str(Path(__file__).resolve().parents[1] / "src")}
        trees = _baseline_tree(rev, tmp) if rev else here
        for mode in modes:
            got: dict[str, list[list[float]]] = {k: [] for k in trees}
            for _ in range(rounds):
                for label, path in trees.items():
                    got[label].append(_child(path, "--reset-cost", mode))
            med = {k: (statistics.median(w for w, _ in v), statistics.median(c for _, c in v))
                   for k, v in got.items()}  # fmt: skip
            for label, (wall, cpu) in med.items():
                print(f"  {mode:4s} {label:24s} {wall * 1e6:6.0f} us per robot (CPU "
                      f"{cpu * 1e6:.0f} us; over an 800-step episode {wall / 800 * 1e9:.0f} ns "
                      f"per robot-step; rounds: "
                      f"{', '.join(f'{w * 1e6:.0f}' for w, _ in got[label])})")  # fmt: skip
            if rev:
                (w_new, c_new), (w_old, c_old) = med.values()
                print(f"  {mode:4s} ratio baseline / this tree: wall {w_old / w_new:.2f}x, CPU "
                      f"{c_old / c_new:.2f}x")  # fmt: skip
    print(f"load average at the end {os.getloadavg()[0]:.2f}")


def processor() -> str:
    """The processor's model name (``/proc/cpuinfo``; else ``platform``): the figures
    differ by machine, and by a factor of 2 or more between the machines of this
    project's CI."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def against_baseline(rev: str, rounds: int, modes: list[str], n: int = 4096, threads: int = 1
                     ) -> None:  # fmt: skip
    """This tree against revision ``rev``, alternating child processes (module doc)."""
    here = Path(__file__).resolve()
    with tempfile.TemporaryDirectory() as tmp:
        trees = _baseline_tree(rev, tmp)
        print(f"{processor()}; N = {n}, {threads} thread(s); load average "
              f"{os.getloadavg()[0]:.2f} at the start")  # fmt: skip
        for mode in modes:
            got: dict[str, list[tuple[float, float]]] = {k: [] for k in trees}
            for _ in range(rounds):
                for label, path in trees.items():
                    env = dict(os.environ, PYTHONPATH=path)
                    out = subprocess.run([sys.executable, str(here), "--rate", mode, str(n),
                                          "--threads", str(threads)], check=True,
                                         capture_output=True, text=True,
                                         env=env).stdout  # fmt: skip
                    got[label].append(tuple(json.loads(out.strip().splitlines()[-1])))
            med = {k: (statistics.median(r for r, _ in v), statistics.median(c for _, c in v))
                   for k, v in got.items()}  # fmt: skip
            for label, (rate, cpu) in med.items():
                print(f"  {mode:4s} {label:24s} {rate:12,.0f} robot-steps/s  CPU "
                      f"{cpu * 1e9:6.0f} ns per robot-step  (rounds: "
                      f"{', '.join(f'{r:,.0f}' for r, _ in got[label])})")  # fmt: skip
            (r_new, c_new), (r_old, c_old) = med.values()
            print(f"  {mode:4s} ratio this / baseline: rate {r_new / r_old:.2f}x, CPU per "
                  f"robot-step {c_old / c_new:.2f}x less")  # fmt: skip
        print(f"load average at the end {os.getloadavg()[0]:.2f}")


def _baseline_package(rev: str, tmp: str) -> str:
    """The directory in ``tmp`` that holds revision ``rev``'s package as
    ``auralservo_baseline`` (exported with ``git archive``). Its modules must import one
    another relatively, else they would import this tree's: refused."""
    pkg = Path(tmp) / "auralservo_baseline"
    (_export_src(rev, tmp) / "auralservo").rename(pkg)
    for f in pkg.rglob("*.py"):
        for line in f.read_text().splitlines():
            if line.lstrip().startswith(("from auralservo", "import auralservo")):
                raise SystemExit(f"--in-process: {rev}'s {f.relative_to(tmp)} imports the "
                                 f"package absolutely ({line.strip()!r}); use --baseline "
                                 "without --in-process")  # fmt: skip
    return tmp


def against_baseline_in_process(rev: str, modes: list[str], n: int = 4096, threads: int = 1,
                                steps: int = 100) -> None:  # fmt: skip
    """This tree against revision ``rev`` in one process: both worlds built from the same
    seed and stepped alternately (law and world step, the order swapped every step), so that
    both run in the machine's same minutes; the median time per robot-step of each and the
    ratio of their total times (module doc). Both share the process's numba threading layer
    (with ``--threads`` above 1, whichever the packages' imports asked for last)."""
    if any(m.startswith("env-") for m in modes):
        raise SystemExit("--in-process compares the world's modes (fast, full) only")
    import importlib

    with tempfile.TemporaryDirectory() as tmp:
        sys.path.insert(0, _baseline_package(rev, tmp))
        try:
            base = {k: importlib.import_module(f"auralservo_baseline.{k}")
                    for k in ("batched", "experiments.schema", "experiments.build")}  # fmt: skip
        finally:
            sys.path.remove(tmp)
        numba.set_num_threads(threads)
        print(f"{processor()}; N = {n}, {threads} thread(s), {steps} steps each, alternating in "
              f"one process; load average {os.getloadavg()[0]:.2f} at the start")  # fmt: skip
        trees = {"this tree": (BatchedWorld, BatchedServo, load_scenario, ScenarioBuild, RUNNING),
                 f"baseline {rev}": (base["batched"].BatchedWorld, base["batched"].BatchedServo,
                                     base["experiments.schema"].load_scenario,
                                     base["experiments.build"].ScenarioBuild,
                                     base["batched"].RUNNING)}  # fmt: skip
        for mode in modes:
            runs = {}
            for label, (world_cls, law_cls, load, build, running) in trees.items():
                world = world_cls(load(SCENARIO), n, ranges=RANGES, mode=mode)
                world.reset(n)
                law = law_cls(build(world.scenario).servo())
                cmd = np.zeros((n, 2))
                for _ in range(3):  # warm: compile, first rooms
                    law.commands(world.energies, world.desired_energy, out=cmd)
                    world.step(cmd)
                runs[label] = (world, law, cmd, running, [])
            labels = list(runs)
            for k in range(steps):
                for label in labels if k % 2 == 0 else labels[::-1]:
                    world, law, cmd, running, times = runs[label]
                    done = np.flatnonzero(world.status != running)
                    if done.size:
                        world.reset_robots(done)  # not timed
                    live = int(np.count_nonzero(world.status == running))
                    t = time.perf_counter()
                    law.commands(world.energies, world.desired_energy, out=cmd)
                    world.step(cmd)
                    times.append(((time.perf_counter() - t), live))
            total = {}
            for label, (*_, times) in runs.items():
                per = [t / live for t, live in times]
                total[label] = sum(t for t, _ in times) / sum(live for _, live in times)
                print(f"  {mode:4s} {label:24s} {1 / total[label]:12,.0f} robot-steps/s  "
                      f"(median step {statistics.median(per) * 1e9:6.0f} ns per robot-step)")
            new, old = total.values()
            print(f"  {mode:4s} ratio this / baseline: {old / new:.3f}x")
        print(f"load average at the end {os.getloadavg()[0]:.2f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer steps and repeats")
    ap.add_argument("--baseline", metavar="REV", help="compare this tree with revision REV")
    ap.add_argument("--rounds", type=int, default=3, help="child processes per tree and mode")
    ap.add_argument("--modes", default="fast,full", help="modes for --baseline")
    ap.add_argument("--threads", type=int, default=1, help="numba threads for --baseline")
    ap.add_argument("--n", type=int, default=4096, help="robots for --baseline")
    ap.add_argument("--in-process", action="store_true",
                    help="with --baseline: both trees in one process, stepped alternately")
    ap.add_argument("--steps", type=int, default=100, help="steps of each for --in-process")
    ap.add_argument("--reset", action="store_true",
                    help="only the cost of a new episode (with --baseline: beside REV's)")
    ap.add_argument("--rate", nargs=2, metavar=("MODE", "N"), help=argparse.SUPPRESS)
    ap.add_argument("--reset-cost", metavar="MODE", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.rate:
        print(json.dumps(one_rate(args.rate[0], args.threads, int(args.rate[1]))))
        return
    if args.reset_cost:
        numba.set_num_threads(1)
        print(json.dumps(reset_costs(args.reset_cost)))
        return
    if args.reset:
        reset_report(args.baseline, args.rounds, args.modes.split(","))
        return
    if args.baseline and args.in_process:
        against_baseline_in_process(args.baseline, args.modes.split(","), n=args.n,
                                    threads=args.threads, steps=args.steps)
        return
    if args.baseline:
        against_baseline(args.baseline, args.rounds, args.modes.split(","), n=args.n,
                         threads=args.threads)
        return
    repeats = 1 if args.quick else 3
    print(f"{processor()}; numba {numba.__version__}, threading layer requested "
          f"{numba.config.THREADING_LAYER} ({', '.join(numba.config.THREADING_LAYER_PRIORITY)}), "
          f"OMP_WAIT_POLICY={os.environ.get('OMP_WAIT_POLICY')}, "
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
                budget = (100_000 if mode == "full" else 400_000) * (1 if args.quick else 4)
                steps = max(10, min(200, budget // n))
                batched_rate(world, law, 3, 1)  # warm: compile, first rooms
                rate, cpu = batched_rate(world, law, steps, repeats)
                rows.append((threads, mode, n, rate, cpu))
                print(f"threads {threads}  {mode:4s}  N = {n:5d}: {rate:12,.0f} robot-steps/s"
                      f"  ({rate / scalar:7.1f} x scalar; CPU {cpu * 1e9:7.0f} ns per "
                      f"robot-step)")  # fmt: skip
    print(f"load average after the rates: {os.getloadavg()[0]:.2f}")
    numba.set_num_threads(1)
    fw = following_world(4096)
    fw.reset(4096)
    budget = 100_000 * (1 if args.quick else 4)
    steps = max(10, min(200, budget // 4096))
    batched_rate(fw, law, 3, 1)
    moving, _ = batched_rate(fw, law, steps, repeats)
    static = next(r for t_, m_, n, r, _c in rows if (t_, m_, n) == (1, "full", 4096))
    print(f"a moving source ({FOLLOWING}, walking from t = 0), full, N = 4096, 1 thread: "
          f"{moving:,.0f} robot-steps/s ({moving / static:.2f} x the static source's rate "
          f"above)")  # fmt: skip
    print("the vector environment's step (gymnasium.make_vec, one thread; a learner's "
          "loop without its policy):")
    for mode in ("full", "fast"):
        for n in (64, 4096):
            steps = max(10, min(200, (30_000 if mode == "full" else 300_000) // n))
            rate, cpu = env_rate(mode, n, steps=steps, repeats=repeats)
            print(f"  {mode:4s}  N = {n:5d}: {rate:12,.0f} robot-steps/s  (CPU {cpu * 1e9:7.0f}"
                  f" ns per robot-step)")  # fmt: skip
    print("stages, N = 4096, one thread (thread CPU time per robot-step, best of the repeats):")
    for name, sec in stages(repeats).items():
        print(f"  {name:58s} {sec * 1e9:8.0f} ns")
    bw = bandwidth()
    f64 = floors(4096, repeats)
    print(f"limit estimates (one thread, thread CPU time): the full model's image sums' "
          f"arithmetic floor (126 sqrt + div per robot, vectorized, float64) {f64 * 1e9:.0f} ns "
          f"per robot-step; memory: streaming copy {bw / 1e9:.1f} GB/s; serial code: "
          f"{latency() * 1e9:.2f} ns per link of a dependent multiply-add chain")  # fmt: skip
    if (os.cpu_count() or 1) >= 2:
        vec, chain = second_thread()
        print(f"the second thread's speed-up on the same kernels: the image sums' floor "
              f"(vector sqrt + div) {vec:.2f}x, dependent multiply-add chains {chain:.2f}x "
              f"(two full cores: about 2x on both)")  # fmt: skip
    for mode in ("full", "fast"):
        b = bytes_per_robot_step(mode)
        for t_, m_, n, _rate, cpu in rows:
            if t_ == 1 and m_ == mode and n == 4096:
                floor = (f" {cpu / f64:.1f} x its arithmetic floor (float64);" if mode == "full"
                         else "")  # fmt: skip
                print(f"  {mode} at N = 4096, 1 thread: CPU {cpu * 1e9:.0f} ns per robot-step ="
                      f"{floor} {b} bytes per robot-step, {b / bw * 1e9:.1f} ns at the copy's"
                      f" bandwidth ({cpu / (b / bw):.1f} x)")  # fmt: skip
    for mode in ("full", "fast"):
        cost = reset_cost(mode)
        print(f"a new episode ({mode}): {cost * 1e6:,.0f} us per robot, not in the rates above;"
              f" over an 800-step episode {cost / 800 * 1e9:,.0f} ns per robot-step")  # fmt: skip
    print(f"threading layer used: {numba.threading_layer()}; "
          f"load average at the end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
