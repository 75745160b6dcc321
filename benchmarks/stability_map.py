"""Where the law is locally stable: eigenvalues of J J-hat^+ over a grid of source positions.

For each task, ILD feature and estimate strategy, the fraction of source positions in front
of the robot (y_s > 0) at 0.3-4 m from the microphone midpoint where every eigenvalue of
J J-hat^+ has a positive real part (auralservo.core.analysis.closed_loop_eigenvalues), and
the same behind the robot (y_s < 0). Free field, E* taught at 0.8 m.

    .venv/bin/python benchmarks/stability_map.py
"""

from __future__ import annotations

import numpy as np

import auralservo as asv
from auralservo.core.analysis import stability_margin

XS = np.linspace(-4.0, 4.0, 81)
YS = np.linspace(0.1, 4.0, 40)


def fraction(servo: asv.Servo, ys: np.ndarray) -> float:
    m = stability_margin(servo, XS, ys)
    x, y = np.meshgrid(XS, ys)
    r = np.hypot(x, y)
    ring = (r >= 0.3) & (r <= 4.0) & np.isfinite(m)
    return float(np.mean(m[ring] > 0))


def main() -> None:
    print(f"{'task':12s} {'ild':6s} {'estimate':9s} {'ahead':>7s} {'behind':>7s}")
    for task in ("ild+energy", "ild", "ild-pinv"):
        for ild in ("ratio", "log"):
            for name, est in (("fixed", asv.FixedEstimate()), ("circle", asv.CircleEstimate())):
                servo = asv.Servo(asv.MicPair(), task=task, ild=ild, estimate=est)
                servo.set_desired(rho=1.0, energy=1.0)
                ahead, behind = fraction(servo, YS), fraction(servo, -YS)
                print(f"{task:12s} {ild:6s} {name:9s} {ahead:7.1%} {behind:7.1%}")


if __name__ == "__main__":
    main()
