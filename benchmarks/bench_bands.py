"""The octave-band modes against the broadband modes: cost and fidelity.

Cost (side by side in one run, medians per call): ``energies()`` and ``mean_energies()``
of the broadband energy engine and of the octave-band engine (pink noise: all 8 bands
fed; speech-shaped: 6), on the 8 x 6 x 3 m room at RT60 0.58 s driving the poses of
``bench_acoustics_engines.py``, and the engines' construction; then the signal engine's
``render()`` per 50 ms step (2400 samples), broadband and octave bands (white noise: 8
bands; speech-shaped: 6), interleaved step by step: median and mean wall-clock time and
the thread's CPU time.

Fidelity (``--validate``): both modes against pyroomacoustics' own multi-band full-order
RIRs, convolved with white, pink and speech-shaped noise and windowed by the robot's
estimator (:mod:`auralservo.experiments.validate_bands`).

Usage: ``.venv/bin/python benchmarks/bench_bands.py [--steps N] [--signal-steps N] [--validate]
[--poses N]``.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

# the same moving poses and step as the engines' benchmark (this directory is on the path)
from bench_acoustics_engines import PERIOD, STEP, poses  # noqa: E402

from auralservo.acoustics.bands import signal_spectrum  # noqa: E402
from auralservo.acoustics.energy_engine import EnergyEngine  # noqa: E402
from auralservo.acoustics.rooms import ShoeboxRoom  # noqa: E402
from auralservo.acoustics.signal_engine import SignalEngine  # noqa: E402
from auralservo.acoustics.signals import PinkNoise, SpeechShapedNoise, WhiteNoise  # noqa: E402
from auralservo.experiments.validate_bands import format_bands, validate_bands  # noqa: E402


def timing(steps: int) -> None:
    room = ShoeboxRoom((8.0, 6.0, 3.0), rt60=0.58)
    _ = room.band_rt60s  # per-band T30s: computed once per room, cached
    specs = {"pink": signal_spectrum(PinkNoise()), "speech": signal_spectrum(SpeechShapedNoise())}
    engines: dict[str, EnergyEngine] = {}
    build: dict[str, float] = {}
    for name, spec in (("broadband", None), ("octave, pink", specs["pink"]),
                       ("octave, speech", specs["speech"])):  # fmt: skip
        t0 = time.perf_counter()
        engines[name] = EnergyEngine(room, rng=0, spectrum=spec)
        build[name] = time.perf_counter() - t0
    ps = poses(steps)
    for eng in engines.values():  # warm-up (kernel load)
        eng.energies(*ps[0])
    times: dict[str, dict[str, list[float]]] = {n: {"energies": [], "mean": []} for n in engines}
    for src, fac, mics in ps:  # interleaved: the modes share the machine's state
        for name, eng in engines.items():
            t0 = time.perf_counter()
            eng.energies(src, fac, mics)
            t1 = time.perf_counter()
            eng.mean_energies(src, fac, mics)
            t2 = time.perf_counter()
            times[name]["energies"].append(t1 - t0)
            times[name]["mean"].append(t2 - t1)
    base = float(np.median(times["broadband"]["energies"]))
    print(f"energy engine, 8 x 6 x 3 m, RT60 0.58 s, {steps} steps (median per call)")
    print(f"  {'mode':<18}{'bands':>6}{'energies() us':>15}{'mean() us':>11}{'x broadband':>13}"
          f"{'build s':>9}{'x real time':>13}")  # fmt: skip
    for name, eng in engines.items():
        e = float(np.median(times[name]["energies"]))
        m = float(np.median(times[name]["mean"]))
        n_bands = len(eng._zones[0].bands) or 1
        print(f"  {name:<18}{n_bands:>6}{e * 1e6:>15.1f}{m * 1e6:>11.1f}{e / base:>13.2f}"
              f"{build[name]:>9.2f}{PERIOD / e:>13.0f}")  # fmt: skip


def signal_timing(steps: int) -> None:
    room = ShoeboxRoom((8.0, 6.0, 3.0), rt60=0.58)
    signals = {"white": WhiteNoise(), "speech": SpeechShapedNoise()}
    engines: dict[str, SignalEngine] = {}
    build: dict[str, float] = {}
    for kind, sig in signals.items():
        x = sig.generate(20.0, 48000, np.random.default_rng(0))
        for mode in ("broadband", "octave"):
            t0 = time.perf_counter()
            engines[f"{mode}, {kind}"] = SignalEngine(room, x, bands=mode, rng=1)
            build[f"{mode}, {kind}"] = time.perf_counter() - t0
    ps = poses(steps)
    wall: dict[str, list[float]] = {n: [] for n in engines}
    cpu: dict[str, list[float]] = {n: [] for n in engines}
    for k, (src, fac, mics) in enumerate(ps):  # interleaved: the modes share the machine
        for name, eng in engines.items():
            t0, c0 = time.perf_counter(), time.thread_time()
            eng.render(k * PERIOD, STEP, src, fac, mics)
            cpu[name].append(time.thread_time() - c0)
            wall[name].append(time.perf_counter() - t0)
    base = float(np.mean(wall["broadband, white"][1:]))
    base_cpu = float(np.mean(cpu["broadband, white"][1:]))
    print(f"signal engine, 8 x 6 x 3 m, RT60 0.58 s, {steps} steps of 50 ms (ms per step)")
    print(f"  {'mode':<18}{'bands':>6}{'median':>8}{'mean':>8}{'CPU mean':>10}"
          f"{'x broadband':>13}{'CPU x bb':>10}{'build s':>9}{'x real time':>13}")  # fmt: skip
    for name, eng in engines.items():
        med = float(np.median(wall[name])) * 1e3
        mean = float(np.mean(wall[name][1:]))
        c = float(np.mean(cpu[name][1:]))
        zb = eng._zones[0].bands
        n_bands = len(zb.bands) if zb is not None else 1
        print(f"  {name:<18}{n_bands:>6}{med:>8.2f}{mean * 1e3:>8.2f}{c * 1e3:>10.2f}"
              f"{mean / base:>13.2f}{c / base_cpu:>10.2f}{build[name]:>9.2f}"
              f"{PERIOD / mean:>13.1f}")  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--validate", action="store_true")
    parser.add_argument("--poses", type=int, default=6)
    parser.add_argument("--windows", type=int, default=20)
    parser.add_argument("--signal-steps", type=int, default=200)
    args = parser.parse_args()
    timing(args.steps)
    print()
    signal_timing(args.signal_steps)
    if args.validate:
        print()
        print("against pyroomacoustics' multi-band full-order RIRs (named materials, air on)")
        print(format_bands(validate_bands(n_poses=args.poses, windows=args.windows)))


if __name__ == "__main__":
    main()
