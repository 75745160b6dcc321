"""Tune the localize-then-move baseline (and look at the servo methods) on tuning starts.

The room scenario of ``auralservo compare`` (RT60 0.58 s), with start poses drawn from
seeds other than the evaluation seed, for a few settings of the pipeline. Prints the
success rate and the outcomes of each setting.

    PYTHONPATH=src python benchmarks/tune_localize_then_move.py [--starts 21] [--workers 2]
"""

from __future__ import annotations

import argparse
import functools

from auralservo.baselines import AstolfiGains, PipelineSettings
from auralservo.experiments.compare import SCENARIOS, run_compare
from auralservo.experiments.methods import localize_then_move, register_method
from auralservo.experiments.sweep import Sweep

SETTINGS = {
    "ltm-default": PipelineSettings(),
    "ltm-slow": PipelineSettings(gains=AstolfiGains(0.3, 1.2, -0.2)),
    "ltm-fast": PipelineSettings(gains=AstolfiGains(0.8, 2.0, -0.4)),
    "ltm-long-probe": PipelineSettings(probe_steps=10, probe_rate=0.6),
    "ltm-history-9": PipelineSettings(history=9),
    "ltm-fixed-approach": PipelineSettings(fixed_approach=True),
    "ltm-no-reverse": PipelineSettings(reverse_within=1e-6),
}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--starts", type=int, default=21)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed", type=int, default=7, help="tuning seed (evaluation uses 2026)")
    ap.add_argument("--servo", action="store_true", help="also the servo methods")
    args = ap.parse_args()
    base = SCENARIOS["room"].factory(False, args.seed)
    SCENARIOS["tune"] = SCENARIOS["room"].__class__(
        lambda quick, seed: Sweep(base.scenario, starts=args.starts, seed=seed,
                                  start=base.start, name="tune"), "tuning starts")
    methods = []
    for name, settings in SETTINGS.items():
        register_method(name, functools.partial(localize_then_move, settings=settings))
        methods.append(name)
    if args.servo:
        methods += ["ild+energy", "log-ild+energy", "itd+energy", "log-ild+itd+energy"]
    result = run_compare(["tune"], methods, seed=args.seed, workers=args.workers, samples=0)
    for m in methods:
        rs = [r for r in result.rows if r["method"] == m]
        ok = sum(bool(r["converged"]) for r in rs)
        coll = sum(r["outcome"] == "collision" for r in rs)
        away = [r for r in rs if abs(r["start_bearing_deg"]) > 90]
        print(f"{m:22s} {ok:3d}/{len(rs)} converged, {coll} collisions, facing away "
              f"{sum(bool(r['converged']) for r in away)}/{len(away)}", flush=True)


if __name__ == "__main__":
    main()
