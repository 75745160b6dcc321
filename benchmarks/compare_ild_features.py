"""The paper's ILD feature (rho) against the log-ILD (ln rho) on the built-in scenarios.

Prints, for each built-in scenario and each ILD feature, the outcome, the final distance and
bearing, and for moving sources the second-half means; then an orientation task from
mirrored poses (the source 30-75 degrees to the left and to the right, 0.5-2 m away), where
the paper's feature stalls on one side.

    .venv/bin/python benchmarks/compare_ild_features.py
"""

from __future__ import annotations

import math

import numpy as np

from auralservo.experiments.build import run_scenario
from auralservo.experiments.schema import builtin_scenarios, load_scenario

SCENARIOS = [name for name in builtin_scenarios() if name.startswith("paper-")]


def builtin_table() -> None:
    print(f"{'scenario':20s} {'ild':6s} {'outcome':10s} {'final d [m]':>11s} {'bearing':>8s} "
          f"{'2nd-half d':>10s} {'2nd-half |b|':>12s}")  # fmt: skip
    for name in SCENARIOS:
        for ild in ("ratio", "log"):
            sc = load_scenario(name).with_overrides(**{"servo.ild": ild})
            r = run_scenario(sc)
            s = r.summary()
            d = f"{s['final_distance_m']:.3f}" if s["desired_distance_m"] else "-"
            print(f"{name:20s} {ild:6s} {s['outcome']:10s} {d:>11s} "
                  f"{s['final_bearing_deg']:+8.2f} {s['mean_distance_second_half_m']:10.2f} "
                  f"{s['mean_abs_bearing_second_half_deg']:12.1f}")  # fmt: skip


def mirrored_orientation() -> None:
    """ILD-only orientation in the paper's room from mirrored poses; final |bearing|."""
    base = load_scenario("paper-orientation")
    src = np.asarray(base["source"]["trajectory"]["position"], dtype=float)
    print("\norientation task (ILD only, rotation only), final |bearing| in degrees, "
          "source to the left / to the right:")  # fmt: skip
    print(f"{'distance':>8s} {'angle':>6s} {'ratio L':>8s} {'ratio R':>8s} {'log L':>7s} {'log R':>7s}")
    for dist in (0.5, 1.0, 2.0):
        for angle in (30.0, 60.0, 75.0):
            row = []
            for ild in ("ratio", "log"):
                for side in (+1.0, -1.0):  # +: source to the robot's left
                    # Midpoint M due east of the source, heading turned so that the
                    # source is `angle` off the heading, to the left (+) or right (-).
                    mx, my = src[0] + dist, src[1]
                    heading = math.pi - side * math.radians(angle)
                    off = base["robot"]["mics"]["offset"]
                    start = [mx - off * math.cos(heading), my - off * math.sin(heading), heading]
                    sc = base.with_overrides(**{"servo.ild": ild, "robot.start": start,
                                                "duration": 20.0})  # fmt: skip
                    r = run_scenario(sc)
                    row.append(abs(r.final_bearing_deg))
            print(f"{dist:8.1f} {angle:6.0f} " + " ".join(f"{v:8.1f}" for v in row))


if __name__ == "__main__":
    builtin_table()
    mirrored_orientation()
