"""Cost of one Servo.step with each option beyond the paper, against the paper's law.

Run: .venv/bin/python benchmarks/bench_servo_options.py
Prints the median time of one step per configuration, measured in the same run and
interleaved batch by batch, and each one's ratio to the paper's law.
"""

from __future__ import annotations

import statistics
import time

import numpy as np

import auralservo as asv
from auralservo.core.feedforward import FeedForward
from auralservo.core.frontback import FrontBackProbe
from auralservo.sensing.activity import ActivityDetector

CONFIGS = {
    "paper's law": {},
    "saturation=clip": {"saturation": "clip"},
    "feedforward": {"feedforward": FeedForward()},
    "activity (hold)": {"activity": ActivityDetector()},
    "activity + subtract": {"activity": ActivityDetector(subtract=True)},
    "activity, silence=predict": {"activity": ActivityDetector(silence="predict")},
    "activity, average=0.25": {"activity": ActivityDetector(average=0.25)},
    "activity, floor=minimum": {"activity": ActivityDetector(floor="minimum", subtract=True)},
    "frontback (after the probe)": {"frontback": FrontBackProbe()},
    "all of them": {"saturation": "clip", "feedforward": FeedForward(),
                    "activity": ActivityDetector(subtract=True), "frontback": FrontBackProbe()},
}
WINDOWS = 2000


def servo(options: dict) -> asv.Servo:
    s = asv.Servo(asv.MicPair(), **options)
    s.set_desired(rho=1.0, energy=1.0)
    return s


def main() -> None:
    rng = np.random.default_rng(0)
    # 10 silent windows (the floor), then the source: energies within 5 % of 0.8 E* (so
    # every window is heard and servoed on), ILD within +-1 dB.
    level = np.concatenate([np.full(10, 0.01), 0.8 * (1 + 0.05 * rng.uniform(-1, 1, WINDOWS))])
    ild = 10 ** (rng.uniform(-0.1, 0.1, size=level.size))
    pairs = [(float(e), float(e * r)) for e, r in zip(level, ild)]
    times: dict[str, list[float]] = {name: [] for name in CONFIGS}
    for _ in range(7):
        for name, options in CONFIGS.items():
            s = servo(options)
            for left, right in pairs[:100]:  # past the probe and the floor's first windows
                s.step(left=left, right=right)
            t0 = time.perf_counter()
            for left, right in pairs:
                s.step(left=left, right=right)
            times[name].append((time.perf_counter() - t0) / len(pairs))
    base = statistics.median(times["paper's law"])
    for name, samples in times.items():
        m = statistics.median(samples)
        print(f"{name:28s} {1e6 * m:7.2f} us per step   {m / base:5.2f}x the paper's law")


if __name__ == "__main__":
    main()
