"""Cost of one control step against one SRP-PHAT direction-of-arrival estimate.

One control step is what the robot computes per iteration: ``frame_energies`` on the
last 2560 x 2 samples (10 frames of 256 at 48 kHz) and ``Servo.command``. The reference
is the localization step a classic pipeline pays for on the same block: the STFT
(nfft 512, hop 256) and pyroomacoustics' SRP-PHAT over 2 microphones.

Run: .venv/bin/python benchmarks/bench_control_step.py [--baseline REV]
Prints medians over repeated batches measured in the same run, and their ratio. With
``--baseline REV`` it also times the control step of git revision REV against this
checkout's, interleaved in the same run (see benchmarks/baseline.py).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time

import numpy as np
import pyroomacoustics as pra

import auralservo as asv

FS = 48000
NFFT = 512


def median_seconds(fn, number: int, repeat: int) -> float:
    samples = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        samples.append((time.perf_counter() - t0) / number)
    return statistics.median(samples)


def make_control_step():
    rng = np.random.default_rng(0)
    block = rng.standard_normal((2560, 2))
    mics = asv.MicPair(spacing=0.31, offset=0.30)
    servo = asv.Servo(mics, task="ild+energy")
    servo.set_desired(rho=1.0, energy=0.5)

    def control_step():
        e_left, e_right = asv.frame_energies(block)
        return servo.command(left=e_left, right=e_right)

    return block, mics, control_step


def child() -> None:
    """The control step alone, as one JSON line (for --baseline)."""
    _, _, control_step = make_control_step()
    control_step()
    times = [median_seconds(control_step, 2000, 3) for _ in range(7)]
    print(json.dumps({"control step [us]": statistics.median(times) * 1e6}))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", metavar="REV", help="also time git revision REV, side by side")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        return child()
    if args.baseline:
        from baseline import compare

        compare(sys.argv[0], args.baseline, [])
    block, mics, control_step = make_control_step()

    d = mics.spacing
    array = np.array([[0.0, d / 2], [0.0, -d / 2]]).T  # left on +y, right on -y (REP-103)
    doa = pra.doa.algorithms["SRP"](array, FS, NFFT, c=343.0, num_src=1)

    def srp_step():
        x = block.T
        frames = np.lib.stride_tricks.sliding_window_view(x, NFFT, axis=1)[:, :: NFFT // 2]
        spectra = np.fft.rfft(frames * np.hanning(NFFT), axis=-1)  # (mics, snapshots, bins)
        doa.locate_sources(spectra.transpose(0, 2, 1), freq_range=[300.0, 8000.0])
        return doa.azimuth_recon

    control_step(), srp_step()  # warm-up
    # Interleave the two measurements so that machine load affects both alike.
    control, srp = [], []
    for _ in range(7):
        control.append(median_seconds(control_step, 2000, 3))
        srp.append(median_seconds(srp_step, 20, 3))
    t_control, t_srp = statistics.median(control), statistics.median(srp)
    print(f"control step (frame_energies 2560x2 + command): {t_control * 1e6:8.2f} us (median)")
    print(f"SRP-PHAT DOA (STFT nfft {NFFT} + pyroomacoustics SRP, 2 mics): "
          f"{t_srp * 1e6:8.1f} us (median)")  # fmt: skip
    print(f"ratio SRP-PHAT / control step: {t_srp / t_control:8.1f}x")
    print(f"target: control step well under 20 us -> {'met' if t_control < 20e-6 else 'NOT met'}")


if __name__ == "__main__":
    main()
