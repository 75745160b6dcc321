"""Closed-loop episodes through the acoustic engines, against real time and full-order ISM.

The episode is the paper's positioning task (built-in scenario ``paper-positioning``):
8 x 6 x 3 m room, RT60 = 0.58 s, 48 kHz, 50 ms control period, white-noise loudspeaker,
20 dB SNR at the desired pose. Measured in one run, on one core (the script pins itself):

* the signal-level engine's episode (audio rendering, streaming estimator, servo, robot),
  as simulated seconds per wall-clock second;
* the same per-step cost against recomputing full-order pyroomacoustics RIRs at every step
  (a fresh ShoeBox at the inverse-Sabine order, ``compute_rir``, and the convolution of the
  block), timed on a few of the episode's own poses;
* the energy-domain engine's episode (longer by default, 300 s, so that the one-off set-up
  of teaching and building the engines is amortised), as simulated seconds per wall-clock
  second.

Run: .venv/bin/python benchmarks/bench_closed_loop.py [--duration S] [--pra-steps N]
     [--baseline REV]

With ``--baseline REV`` it also times both engines' closed-loop steps with git revision
REV against this checkout's, interleaved in the same run (see benchmarks/baseline.py).
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"
if hasattr(os, "sched_setaffinity"):
    os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})

import argparse  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
import pyroomacoustics as pra  # noqa: E402
from scipy.signal import oaconvolve  # noqa: E402

try:  # noqa: E402
    from auralservo.experiments.build import run_scenario
    from auralservo.experiments.schema import load_scenario
except ImportError:  # a revision from before the subpackages, for --baseline
    from auralservo.runner import run_scenario
    from auralservo.scenario import load_scenario


class StepClock:
    """on_step callback that records the wall time of every control step."""

    def __init__(self) -> None:
        self.stamps: list[float] = []

    def __call__(self, *args) -> None:
        self.stamps.append(time.perf_counter())

    def per_step(self) -> float:
        return statistics.median(np.diff(self.stamps))


def episode(engine: str, duration: float):
    scenario = load_scenario("paper-positioning").with_overrides(engine=engine, duration=duration)
    clock = StepClock()
    t0 = time.perf_counter()
    result = run_scenario(scenario, on_step=clock)
    return result, time.perf_counter() - t0, clock


def full_order_step(result, k: int, rt60: float, size: tuple[float, float, float]) -> float:
    """Seconds to recompute full-order RIRs at step k's poses and filter one block."""
    absorption, order = pra.inverse_sabine(rt60, list(size))
    pose = result.pose[k]
    mics = result.mics
    mid = pose[:2] + mics.offset * np.array([np.cos(pose[2]), np.sin(pose[2])])
    left = np.array([-np.sin(pose[2]), np.cos(pose[2])]) * mics.spacing / 2
    mic_xyz = np.array([[*(mid + left), mics.height], [*(mid - left), mics.height]]).T
    block = np.random.default_rng(k).standard_normal(2400)
    t0 = time.perf_counter()
    room = pra.ShoeBox(list(size), fs=48000, materials=pra.Material(absorption),
                       max_order=order, air_absorption=False)  # fmt: skip
    room.add_source([*result.source[k], 0.4])
    room.add_microphone_array(mic_xyz)
    room.compute_rir()
    for rir in (room.rir[0][0], room.rir[1][0]):
        oaconvolve(block, rir)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0, help="simulated seconds")
    ap.add_argument("--energy-duration", type=float, default=300.0,
                    help="simulated seconds of the energy-engine episode")  # fmt: skip
    ap.add_argument("--pra-steps", type=int, default=3, help="full-order steps to time")
    ap.add_argument("--baseline", metavar="REV", help="also time git revision REV, side by side")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        _, _, sig = episode("signal", args.duration)
        _, _, en = episode("energy", args.energy_duration)
        print(json.dumps({"signal engine step [ms]": sig.per_step() * 1e3,
                          "energy engine step [us]": en.per_step() * 1e6}))  # fmt: skip
        return
    if args.baseline:
        from baseline import compare

        passed = ["--duration", str(args.duration), "--energy-duration", str(args.energy_duration)]
        compare(sys.argv[0], args.baseline, passed)

    signal, wall_signal, clock_signal = episode("signal", args.duration)
    energy, wall_energy, clock_energy = episode("energy", args.energy_duration)
    steps = np.linspace(0, len(signal) - 1, args.pra_steps).astype(int)
    full = statistics.median(full_order_step(signal, int(k), 0.58, (8.0, 6.0, 3.0))
                             for k in steps)  # fmt: skip

    dt = 0.05
    sig_step, en_step = clock_signal.per_step(), clock_energy.per_step()
    print(f"episode: paper-positioning, {args.duration:.0f} s simulated, 50 ms steps, 1 core")
    print(f"signal engine : {wall_signal:7.2f} s wall for the run (setup and teaching "
          f"included), {sig_step * 1e3:7.3f} ms per step (median)")  # fmt: skip
    print(f"  faster than real time: {args.duration / wall_signal:8.1f}x whole run, "
          f"{dt / sig_step:8.1f}x per step   (target >= 10x)")  # fmt: skip
    print(f"full-order pyroomacoustics RIRs per step: {full * 1e3:9.1f} ms (median of "
          f"{len(steps)} steps)")  # fmt: skip
    print(f"  signal engine faster than full-order ISM per step: {full / sig_step:8.1f}x "
          "(target >= 50x)")
    print(f"energy engine : {wall_energy:7.2f} s wall for a {args.energy_duration:.0f} s run, "
          f"{en_step * 1e6:7.1f} us per step (median)")  # fmt: skip
    print(f"  faster than real time: {args.energy_duration / wall_energy:8.1f}x whole run, "
          f"{dt / en_step:8.1f}x per step   (target >= 1000x)")  # fmt: skip
    print(f"final distance: signal {signal.final_distance:.3f} m, energy "
          f"{energy.final_distance:.3f} m (desired 0.8 m)")  # fmt: skip


if __name__ == "__main__":
    main()
