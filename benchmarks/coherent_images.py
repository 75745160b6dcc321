"""The energy engine's mean energies against the signal engine's RIR energy, sum(h**2).

40 poses per RT60 (0.3, 0.58, 0.88 s) in the 8 x 6 x 3 m room: the source at the
microphones' height (0.4 m) in two thirds of them, the robot 0.1 m from a wall in a
quarter.  For white noise the signal engine's expected window energy is exactly
``sum(h**2)`` of its RIR (early images and the episode's tail), so this measures how the
energy engine sums the images, without window fluctuation.  Prints the mean and the
largest level and ILD differences (energy minus signal engine, dB).  Run it on another
revision with ``PYTHONPATH=<that revision's src>`` to compare (the image sums of a
revision before coherent images were incoherent).

Run: .venv/bin/python benchmarks/coherent_images.py [--poses N]
"""

from __future__ import annotations

import argparse

import numpy as np

from auralservo.acoustics.energy_engine import EnergyEngine
from auralservo.acoustics.rooms import ShoeboxRoom
from auralservo.acoustics.signal_engine import SignalEngine

HALF = np.array([[0.0, 0.155, 0.0], [0.0, -0.155, 0.0]])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--poses", type=int, default=40)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    for rt in (0.3, 0.58, 0.88):
        room = ShoeboxRoom((8.0, 6.0, 3.0), rt60=rt)
        energy = EnergyEngine(room, rng=0)
        model = SignalEngine(room, np.zeros(10), rng=1).models()[0]
        d_level, d_ild = [], []
        for k in range(args.poses):
            yaw = rng.uniform(-np.pi, np.pi)
            rot = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0],
                            [0, 0, 1]])  # fmt: skip
            y = 0.1 + 0.155 if k % 4 == 1 else rng.uniform(0.3, 5.7)
            mid = np.array([rng.uniform(0.3, 7.7), y, 0.4])
            mics = mid + HALF @ rot.T
            inside = lambda m: np.all(m[:, :2] >= 0.1) and np.all(m[:, :2] <= [7.9, 5.9])  # noqa: E731
            if not inside(mics):
                mics = mid + HALF
                if not inside(mics):
                    continue
            src = np.array([rng.uniform(0.1, 7.9), rng.uniform(0.1, 5.9), 0.4 if k % 3 else 1.1])
            es = np.sum(model.rirs(src, 0.0, mics) ** 2, axis=1)
            e = energy.mean_energies(src, 0.0, mics)
            d_level.append(10 * np.log10(e.mean() / es.mean()))
            d_ild.append(10 * np.log10(e[1] / e[0]) - 10 * np.log10(es[1] / es[0]))
        lv, il = np.array(d_level), np.array(d_ild)
        print(f"RT60 {rt:.2f} s, {lv.size} poses: level mean {lv.mean():+.3f} dB, max "
              f"{np.abs(lv).max():.3f} dB; ILD mean {il.mean():+.3f} dB, "
              f"max {np.abs(il).max():.3f} dB")  # fmt: skip


if __name__ == "__main__":
    main()
