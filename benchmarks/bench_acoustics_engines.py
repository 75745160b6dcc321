"""Engine-level timing of the acoustic simulators (prints figures; not a test).

Setting (DESIGN.md sections 5 and 8): 8 x 6 x 3 m room, RT60 = 0.58 s, 48 kHz,
50 ms control period (2400 samples per step), a robot driving towards a
moving source.  Measured side by side in one run, medians per step:

* the signal-level engine (early image sources per step + fixed diffuse tail,
  crossfaded time-varying convolution, noise), including the RIR computation: median and
  mean wall-clock time per step (the mean counts the steps that compute the tail's next
  chunk) and the thread's CPU time (less sensitive to other processes' load);
* full-order pyroomacoustics: a fresh ShoeBox at the ``inverse_sabine`` order
  (74), ``compute_rir`` and the block convolution, for a few steps only;
* the energy-domain engine (``energies()``, with fluctuation, for an omni and the
  paper's loudspeaker, and ``mean_energies()``); the first call, which loads (or on a
  fresh checkout compiles) its kernel, is timed apart.

Usage: ``.venv/bin/python benchmarks/bench_acoustics_engines.py [--steps N] [--baseline REV]``.
Pin to one core with e.g. ``taskset -c 0`` for the single-core figures.  With
``--baseline REV`` it times the signal engine's step and the energy engine's calls of git
revision REV against this checkout's, interleaved in the same run (benchmarks/baseline.py).
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
import pyroomacoustics as pra  # noqa: E402
from scipy.signal import oaconvolve  # noqa: E402

from auralservo.acoustics._images import pra_shoebox  # noqa: E402
from auralservo.acoustics.directivity import Loudspeaker  # noqa: E402
from auralservo.acoustics.energy_engine import EnergyEngine  # noqa: E402
from auralservo.acoustics.rooms import ShoeboxRoom  # noqa: E402
from auralservo.acoustics.signal_engine import SignalEngine  # noqa: E402

FS = 48000
STEP = 2400
PERIOD = STEP / FS
HALF = np.array([[0.0, 0.155, 0.0], [0.0, -0.155, 0.0]])


def poses(n: int) -> list[tuple[np.ndarray, float, np.ndarray]]:
    """A robot at 0.3 m/s driving towards a source moving at 0.2 m/s."""
    out = []
    for k in range(n):
        t = k * PERIOD
        src = np.array([6.5 - 0.2 * (t % 10.0) * 0.3, 4.5, 1.0])
        mid = np.array([1.5 + 0.3 * (t % 10.0) * 0.4, 2.5, 0.5])
        out.append((src, np.pi, mid + HALF))
    return out


def engine_steps(args: argparse.Namespace) -> dict[str, float]:
    """Medians per step (ms for the signal engine, us for the energy engine), one JSON line
    for ``--baseline``."""
    room = ShoeboxRoom((8.0, 6.0, 3.0), rt60=args.rt60, noise_db=-30.0)
    signal = np.random.default_rng(0).standard_normal(FS * 20)
    sig_engine = SignalEngine(room, signal, max_order=args.order, rng=1)
    path = poses(args.steps)
    times, cpu = [], []
    for k in range(args.steps):
        src, facing, mics = path[k]
        t, c = time.perf_counter(), time.thread_time()
        sig_engine.render(k * PERIOD, STEP, src, facing, mics)
        cpu.append(time.thread_time() - c)
        times.append(time.perf_counter() - t)
    # the mean counts the steps that compute the tail's next chunk; the CPU time of the
    # thread is less sensitive than the wall clock to other processes on the machine
    out = {
        "signal_step_ms": float(np.median(times)) * 1e3,
        "signal_step_mean_ms": float(np.mean(times[1:])) * 1e3,
        "signal_step_cpu_ms": float(np.median(cpu)) * 1e3,
        "signal_step_cpu_mean_ms": float(np.mean(cpu[1:])) * 1e3,
    }
    for name, kw in (
        ("energy_omni_us", {}),
        ("energy_loudspeaker_us", {"directivity": Loudspeaker()}),
    ):
        eng = EnergyEngine(room, max_order=args.order, rng=2, **kw)
        eng.energies(*path[0])
        e_times = []
        for k in range(args.energy_steps):
            src, facing, mics = path[k % len(path)]
            t = time.perf_counter()
            eng.energies(src, facing, mics)
            e_times.append(time.perf_counter() - t)
        out[name] = float(np.median(e_times)) * 1e6
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=400, help="signal-engine steps")
    ap.add_argument("--energy-steps", type=int, default=20000, help="energy-engine steps")
    ap.add_argument("--pra-steps", type=int, default=3, help="full-order pyroomacoustics steps")
    ap.add_argument("--order", type=int, default=3, help="early image-source order")
    ap.add_argument("--rt60", type=float, default=0.58)
    ap.add_argument("--baseline", metavar="REV", help="also time git revision REV, side by side")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        print(json.dumps(engine_steps(args)))
        return
    if args.baseline:
        sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
        from baseline import compare

        compare(sys.argv[0], args.baseline,
                [f"--steps={args.steps}", f"--energy-steps={args.energy_steps}",
                 f"--order={args.order}", f"--rt60={args.rt60}"])  # fmt: skip
        return

    room = ShoeboxRoom((8.0, 6.0, 3.0), rt60=args.rt60, noise_db=-30.0)
    rng = np.random.default_rng(0)
    signal = rng.standard_normal(FS * 20)
    print(
        f"room {room.size} m, RT60 {args.rt60} s, full order {room.full_order}, "
        f"fs {FS} Hz, step {STEP} samples ({PERIOD * 1e3:.0f} ms), early order {args.order}"
    )

    t = time.perf_counter()
    sig_engine = SignalEngine(room, signal, max_order=args.order, rng=1)
    model = sig_engine.models()[0]
    _ = model.tail
    setup = time.perf_counter() - t
    print(
        f"signal engine setup (image structure, tail calibration and draw): {setup * 1e3:.1f} ms;"
        f" early RIR {model.n_early} taps, tail {model.n_tail} taps"
    )

    path = poses(max(args.steps, args.pra_steps))
    times, cpu = [], []
    for k in range(args.steps):
        src, facing, mics = path[k]
        t, c = time.perf_counter(), time.thread_time()
        sig_engine.render(k * PERIOD, STEP, src, facing, mics)
        cpu.append(time.thread_time() - c)
        times.append(time.perf_counter() - t)
    sig_med = float(np.median(times))
    sig_mean = float(np.mean(times[1:]))
    sig_cpu, sig_cpu_mean = float(np.median(cpu)), float(np.mean(cpu[1:]))

    rir_times = []
    for k in range(min(args.steps, 400)):
        src, facing, mics = path[k]
        t = time.perf_counter()
        model.early_rirs(src, facing, mics)
        rir_times.append(time.perf_counter() - t)

    old = pra.constants.get("rir_hpf_enable")
    pra_times, pra_rir_times = [], []
    for k in range(args.pra_steps):
        src, _, mics = path[k]
        t = time.perf_counter()
        full = pra_shoebox(room.size, room.wall_absorption, room.full_order, FS)
        full.add_source(src)
        full.add_microphone_array(mics.T)
        full.compute_rir()
        t_rir = time.perf_counter() - t
        block = signal[: STEP + len(full.rir[0][0])]
        for m in range(2):
            oaconvolve(block, full.rir[m][0])
        pra_times.append(time.perf_counter() - t)
        pra_rir_times.append(t_rir)
    pra.constants.set("rir_hpf_enable", old)
    pra_med = float(np.median(pra_times))

    energy = EnergyEngine(room, max_order=args.order, noise_power=0.0, rng=2)
    t = time.perf_counter()
    energy.energies(*path[0])
    first = time.perf_counter() - t
    e_times, m_times = [], []
    for k in range(args.energy_steps):
        src, facing, mics = path[k % len(path)]
        t = time.perf_counter()
        energy.energies(src, facing, mics)
        e_times.append(time.perf_counter() - t)
    for k in range(args.energy_steps // 4):
        src, facing, mics = path[k % len(path)]
        t = time.perf_counter()
        energy.mean_energies(src, facing, mics)
        m_times.append(time.perf_counter() - t)
    e_med = float(np.median(e_times))
    m_med = float(np.median(m_times))
    loud = EnergyEngine(room, max_order=args.order, directivity=Loudspeaker(), rng=2)
    l_times = []
    for k in range(args.energy_steps):
        src, facing, mics = path[k % len(path)]
        t = time.perf_counter()
        loud.energies(src, facing, mics)
        l_times.append(time.perf_counter() - t)
    l_med = float(np.median(l_times))

    print()
    print(f"{'engine':<46}{'median/step':>14}{'x real time':>14}")
    rows = [
        ("signal engine (render, incl. RIRs)", sig_med),
        ("  mean over the steps (tail chunks included)", sig_mean),
        ("  thread CPU time, median", sig_cpu),
        ("  thread CPU time, mean", sig_cpu_mean),
        ("  of which early RIRs (image sources + sinc)", float(np.median(rir_times))),
        (f"full-order pyroomacoustics ({room.full_order}) + conv", pra_med),
        ("  of which compute_rir", float(np.median(pra_rir_times))),
        ("energy engine energies(), omni", e_med),
        ("energy engine energies(), loudspeaker", l_med),
        ("energy engine mean_energies(), omni", m_med),
    ]
    for name, v in rows:
        unit = f"{v * 1e3:10.3f} ms" if v > 1e-3 else f"{v * 1e6:10.1f} us"
        print(f"{name:<46}{unit:>14}{PERIOD / v:>13.0f}x")
    print()
    print(f"signal engine vs real time        : {PERIOD / sig_med:8.1f}x  (target >= 20x)")
    print(f"  on the mean step                : {PERIOD / sig_mean:8.1f}x")
    print(f"  on the thread's CPU time (mean) : {PERIOD / sig_cpu_mean:8.1f}x")
    print(f"signal engine vs full-order pra   : {pra_med / sig_med:8.1f}x  (target >= 50x)")
    print(f"energy engine vs real time        : {PERIOD / e_med:8.0f}x  (target >= 1000x)")
    print(f"  loudspeaker source              : {PERIOD / l_med:8.0f}x")
    print(f"energy engine vs signal engine    : {sig_med / e_med:8.1f}x")
    print(f"energy engine first call (kernel load or compile): {first * 1e3:.0f} ms")
    print(
        f"({args.steps} signal steps, {args.pra_steps} pyroomacoustics steps, "
        f"{args.energy_steps} energy steps)"
    )


if __name__ == "__main__":
    main()
