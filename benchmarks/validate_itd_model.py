"""The energy engine's ITD model against the signal engine's GCC-PHAT, pose by pose.

In the 8 x 6 x 3 m room of Fig. 5 (loudspeaker, white noise, 20 dB SNR at the desired
pose), for RT60 0.3 / 0.58 / 0.88 s and start distances 1-3 m at bearings 0-80 degrees, it
renders ``--windows`` windows with the signal engine at a fixed pose, estimates each ITD by
GCC-PHAT, and prints, next to the model's draws at the same pose: the fraction of outliers
(error > 50 us, about 2.4 samples) and the spread (median absolute error) of the others.

    PYTHONPATH=src python benchmarks/validate_itd_model.py [--windows 40] [--omni]
"""

from __future__ import annotations

import argparse
import copy
import math

import numpy as np

from auralservo.acoustics.directivity import emission_gain
from auralservo.acoustics.itd import ITDFluctuation, direct_energies, geometric_itd
from auralservo.experiments.build import ScenarioBuild
from auralservo.experiments.schema import load_scenario, parse_scenario
from auralservo.simulation.robot import Unicycle

OUTLIER = 50e-6


def stats(err: np.ndarray) -> tuple[float, float]:
    out = np.abs(err) > OUTLIER
    inl = np.abs(err[~out])
    return float(out.mean()), float(np.median(inl)) * 1e6 if len(inl) else math.nan


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--windows", type=int, default=40)
    ap.add_argument("--omni", action="store_true", help="an omnidirectional source (compare)")
    ap.add_argument("--rt60", type=float, nargs="+", default=[0.3, 0.58, 0.88])
    args = ap.parse_args()
    model = ITDFluctuation()
    rng = np.random.default_rng(1)
    print(f"{'rt60':>5} {'dist':>5} {'brg':>4} {'q_dB':>6} | {'signal out':>10} {'|err| us':>8}"
          f" | {'model out':>9} {'|err| us':>8}")
    for rt60 in args.rt60:
        data = copy.deepcopy(load_scenario("paper-positioning").data)
        data["environment"]["zones"][0]["rt60"] = rt60
        if args.omni:
            data["source"]["directivity"] = {"kind": "omni"}
        base = parse_scenario({**data, "engine": "signal", "duration": 60.0})
        build = ScenarioBuild(base)
        src = np.array([*build.source.trajectory.position(0.0), build.source.height])
        facing = float(build.source.trajectory.heading(0.0))
        energy = ScenarioBuild(base.with_overrides(engine="energy")).listener()
        energy.reset(np.random.default_rng(0))
        for dist in (1.0, 2.0, 3.0):
            for bearing in (0.0, 40.0, 80.0):
                # the robot at `dist` from the source along the source's facing, source at `bearing`
                m = src[:2] + dist * np.array([math.cos(facing), math.sin(facing)])
                theta = math.atan2(src[1] - m[1], src[0] - m[0]) - math.radians(bearing)
                pose = np.array([m[0] - build.mics.offset * math.cos(theta),
                                 m[1] - build.mics.offset * math.sin(theta), theta])
                mics = Unicycle(build.mics).microphones_xyz(pose)
                tau = geometric_itd(mics, src)
                sig = build.listener(duration=args.windows * 0.06 + 1)
                sig.reset(np.random.default_rng(int(dist * 10 + bearing)))
                errs = []
                for k in range(args.windows):
                    sig.hear(k * 0.05, mics, src, facing)
                    errs.append(sig.last_itd() - tau)
                mean = energy.engine.mean_energies(src, facing, mics)
                gain = emission_gain(energy.engine.directivity, src, facing, mics)
                direct = float(np.mean(direct_energies(mics, src, energy.engine.signal_power,
                                                       gain)))
                q = direct / (float(np.mean(mean)) - direct)
                draws = np.array([model.sample(tau, q, 0.31 / 343, rng) - tau
                                  for _ in range(2000)])
                so, se = stats(np.array(errs))
                mo, me = stats(draws)
                print(f"{rt60:5.2f} {dist:5.1f} {bearing:4.0f} {10 * math.log10(q):6.1f} | "
                      f"{so:10.2f} {se:8.1f} | {mo:9.2f} {me:8.1f}", flush=True)


if __name__ == "__main__":
    main()
