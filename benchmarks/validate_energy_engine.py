"""Print how closely the energy-domain engine matches the signal-level engine.

250 random static poses in five rooms of RT60 0.2 to 0.9 s (noise, self-noise, gain
mismatch and cardioid sources included), image order 3 as in the scenarios: the mean and
the spread of the ILD and energy differences in dB, with the spread the energy engine
predicts from its own window-fluctuation model.

Run: .venv/bin/python benchmarks/validate_energy_engine.py [--order N] [--poses N]
"""

from __future__ import annotations

import argparse

from auralservo.acoustics.validation import compare_engines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--order", type=int, default=3, help="image-source order")
    ap.add_argument("--poses", type=int, default=50, help="poses per room (5 rooms)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    print(compare_engines(poses_per_room=args.poses, max_order=args.order, seed=args.seed))


if __name__ == "__main__":
    main()
