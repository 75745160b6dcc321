"""CPU time per control step of each compared method, side by side, on the same blocks.

One control step is what the robot computes per 2560 x 2 block: the window energies
(``frame_energies``), the GCC-PHAT ITD for methods that use it, and the controller (the
features and the law, or the localization and the go-to-pose controller). Every method
runs on the same blocks in the same process; the figures are medians of ``--repeats``
rounds of ``--blocks`` steps, and the ratios are to the paper's ILD + energy servo. The
parts are timed alone too: energies, GCC-PHAT, and each controller's step on its own.

    PYTHONPATH=src python benchmarks/bench_method_step.py [--blocks 200] [--repeats 7]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from auralservo.core.paper import SAMPLE_RATE, WINDOW_LENGTH
from auralservo.experiments.compare import step_costs
from auralservo.experiments.methods import METHODS
from auralservo.sensing.energies import frame_energies
from auralservo.sensing.itd import gcc_phat_itd


def _median_cpu(fn, items, repeats: int) -> float:
    rounds = []
    for _ in range(repeats):
        t0 = time.thread_time()
        for x in items:
            fn(x)
        rounds.append((time.thread_time() - t0) / len(items))
    return statistics.median(rounds)


def _controller_alone(name: str, inputs: list[tuple[float, float, float]], repeats: int) -> float:
    """Median CPU of the controller's step alone, on precomputed energies and ITDs."""
    from auralservo.experiments.compare import _base, _parsed, _uses_itd
    from auralservo.experiments.methods import method_controller

    ctrl = method_controller(name, _parsed(_base("paper-positioning")))
    ctrl.teach(left=2 * inputs[0][0], right=2 * inputs[0][1], rho=1.0)
    itd = _uses_itd(ctrl)

    def one(x: tuple[float, float, float]) -> None:
        ctrl.step(left=x[0], right=x[1], itd=x[2] if itd else None)

    for x in inputs:  # warm up, and past the baseline's probing
        one(x)
    return _median_cpu(one, inputs, repeats)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--blocks", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    costs = step_costs(list(METHODS), blocks=args.blocks, repeats=args.repeats)
    rng = np.random.default_rng(0)
    audio = rng.standard_normal((args.blocks, WINDOW_LENGTH + 8))
    blocks = [np.stack([1.4 * a[:-8], a[5:-3]], axis=1) for a in audio]  # as step_costs
    energies = _median_cpu(frame_energies, blocks, args.repeats)
    gcc = _median_cpu(lambda b: gcc_phat_itd(b, SAMPLE_RATE, 0.31), blocks, args.repeats)
    inputs = [(*map(float, frame_energies(b)), gcc_phat_itd(b, SAMPLE_RATE, 0.31))
              for b in blocks]  # fmt: skip
    ref = costs["ild+energy"]
    print(f"CPU per control step on {args.blocks} blocks of {WINDOW_LENGTH} x 2, median of "
          f"{args.repeats} rounds")
    print(f"{'method':22s} {'us/step':>9s} {'x ild+energy':>13s} {'controller alone us':>20s}")
    for name, cost in costs.items():
        alone = _controller_alone(name, inputs, args.repeats)
        print(f"{name:22s} {1e6 * cost:9.1f} {cost / ref:13.2f} {1e6 * alone:20.1f}")
    print(f"parts: frame_energies {1e6 * energies:.1f} us, gcc_phat_itd {1e6 * gcc:.1f} us "
          f"({gcc / energies:.1f} x the energies); the budget per step is 60 ms")


if __name__ == "__main__":
    main()
