"""The tail's level against the pose: candidates against pyroomacoustics' ground truth.

For each validation zone (the 8 x 6 x 3 m room at RT60 0.3 / 0.58 / 0.88 s, the
12 x 1.8 x 3 m corridor at 0.7 s) and poses drawn as ``auralservo validate`` draws them
(equal and unequal heights, some 0.1 m from a wall, 0.5-4 m), the level
``10 log10 mean_m sum(h_m**2)`` (the expected level of white noise) of:

* the ground truth: pyroomacoustics' full-order RIR, high-pass and air on, its absorption
  set by the secant method so that its T30 equals the target (as the full validate);
* the model's early images (``RIRModel``, analytic) plus one of three tails:
  ``flat`` (the tail's own level at every pose, as before), ``barron`` (that level times
  Barron's revised-theory factor ``exp(-13.8 r / (c T60))``), ``lattice`` (the zone's fit
  of the full lattice's late energy against distance and height difference,
  :func:`auralservo.acoustics.decay.late_energy_fit`, which the engines use).

Prints per zone the mean and max level difference (model - truth) at equal and at unequal
heights, and the slope of level against log10 distance (dB per decade) of each.

Usage: ``.venv/bin/python benchmarks/late_level.py [--poses N] [--seed S] [--zones ...]``.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from auralservo.acoustics.rir import RIRModel
from auralservo.acoustics.rooms import ShoeboxRoom
from auralservo.experiments.validate import ZONES, _poses, _truth_absorption, _truth_rirs

_DECAY = 6.0 * math.log(10.0)


def zone_levels(zone, n_poses: int, seed: int) -> dict[str, np.ndarray]:
    """Per-pose levels (dB) of the truth and the three candidates, distances, heights."""
    rng = np.random.default_rng(seed)
    room = ShoeboxRoom(zone.size, rt60=zone.rt60)
    model = RIRModel(room)
    poses = _poses(zone, n_poses, rng)
    corridor = min(zone.size[:2]) < 2.5
    alpha, first = _truth_absorption(zone, room.wall_absorption[0], poses[0], 1 if corridor else 2)
    out: dict[str, list[float]] = {k: [] for k in ("truth", "flat", "barron", "lattice", "r", "eq")}
    for k, (src, mics, equal) in enumerate(poses):
        h = first if k == 0 else _truth_rirs(zone, alpha, src, mics)
        out["truth"].append(10 * math.log10(np.mean([np.sum(x**2) for x in h])))
        total = model.expected_energy_gains(src, 0.0, mics)
        factor = model.source_tail_factor(src, mics)
        flat = model.tail_energy_omni
        early = total - flat * factor
        r = float(np.linalg.norm(src - mics.mean(axis=0)))
        barron = flat * math.exp(-_DECAY * r / (model.c * zone.rt60))
        for name, tail in (("flat", flat), ("barron", barron), ("lattice", flat * factor)):
            out[name].append(10 * math.log10(float(np.mean(early + tail))))
        out["r"].append(r)
        out["eq"].append(float(equal))
    return {k: np.array(v) for k, v in out.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--poses", type=int, default=12, help="poses per zone (corridor: half)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--zones", type=int, nargs="*", help="indices into validate.ZONES")
    args = ap.parse_args()
    zones = [ZONES[i] for i in args.zones] if args.zones else list(ZONES)
    print("model - ground truth (dB): mean, max |.| at equal / unequal heights; slope of level "
          "against distance (dB per decade)")  # fmt: skip
    for i, zone in enumerate(zones):
        n = max(4, args.poses // 2) if min(zone.size[:2]) < 2.5 else args.poses
        lv = zone_levels(zone, n, args.seed + 7 * i)
        logd = np.log10(lv["r"])
        slope = {k: float(np.polyfit(logd, lv[k], 1)[0]) for k in ("truth", "flat", "barron",
                                                                   "lattice")}  # fmt: skip
        print(f"{zone.name} ({n} poses, {lv['r'].min():.1f}-{lv['r'].max():.1f} m), truth slope "
              f"{slope['truth']:+.1f} dB/decade")  # fmt: skip
        for name in ("flat", "barron", "lattice"):
            d = lv[name] - lv["truth"]
            eq, ne = d[lv["eq"] == 1], d[lv["eq"] == 0]
            print(f"  {name:<8} all {d.mean():+.2f} (max {np.abs(d).max():.2f})   equal "
                  f"{eq.mean():+.2f} (max {np.abs(eq).max():.2f})   unequal {ne.mean():+.2f} "
                  f"(max {np.abs(ne).max():.2f})   slope {slope[name]:+.1f} "
                  f"({slope[name] - slope['truth']:+.1f})", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
