"""The ``sweep`` and ``experiment`` subcommands.

:func:`register` adds them to the ``auralservo`` parser; each sets ``args.handler``, which
returns the exit code. Errors print one line naming the argument or key and exit with 2;
Ctrl-C exits with 130 and keeps every finished episode (``--resume`` goes on from there).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

__all__ = ["register"]


def _pair(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LOW,HIGH or one number, got {text!r}") from None
    if len(values) == 1:
        values = values * 2
    if len(values) != 2:
        raise argparse.ArgumentTypeError(f"expected LOW,HIGH or one number, got {text!r}")
    return values


def register(subparsers: Any) -> None:
    """Add ``sweep`` and ``experiment`` to ``subparsers``."""
    sw = subparsers.add_parser(
        "sweep", help="run a scenario over a grid of values, start poses and repeats"
    )
    sw.add_argument("scenario", help="a scenario (TOML file or built-in name) or a sweep file")
    sw.add_argument("--vary", action="append", default=[], metavar="KEY=V1,V2,...",
                    help="a dotted scenario key (environment.zones.0.rt60, acoustics.snr_db, "
                    "robot.mics.spacing) or start.distance / start.bearing_deg, and its "
                    "values; repeat for a grid of every combination")  # fmt: skip
    sw.add_argument("--starts", type=int, help="draw N start poses per grid cell (default: "
                    "the scenario's own start)")  # fmt: skip
    sw.add_argument("--distance", type=_pair, metavar="LOW,HIGH",
                    help="distance of the drawn starts from the source, m (default 1,3)")
    sw.add_argument("--bearing", type=_pair, metavar="LOW,HIGH",
                    help="bearing of the source from the drawn starts, degrees (default "
                    "-180,180)")  # fmt: skip
    sw.add_argument("--repeats", type=int, help="episodes per start pose (default 1)")
    sw.add_argument("--seed", type=int, help="the sweep's seed (default 0)")
    sw.add_argument("--distance-tol", type=float, help="success: relative distance (0.10)")
    sw.add_argument("--bearing-tol", type=float, help="success: bearing in degrees (5)")
    sw.add_argument("--engine", choices=("freefield", "energy", "signal"), help="override")
    sw.add_argument("--workers", type=int, default=1, help="local worker processes")
    sw.add_argument("--scheduler", help="address of a Dask distributed scheduler")
    sw.add_argument("--resume", action="store_true", help="go on with the sweep in --out")
    sw.add_argument("--out", type=Path, required=True, help="output directory")
    sw.add_argument("--no-plot", action="store_true", help="skip the figures")
    sw.set_defaults(handler=_guard(_sweep, "sweep"))

    ex = subparsers.add_parser("experiment", help="reproduce one of the paper's experiments")
    from .paper import EXPERIMENTS

    ex.add_argument("name", choices=sorted(EXPERIMENTS), help="the experiment")
    ex.add_argument("--engine", choices=("energy", "signal"), default="energy",
                    help="acoustic engine (default energy)")  # fmt: skip
    ex.add_argument("--out", type=Path, help="output directory (default out/experiments/NAME)")
    ex.add_argument("--quick", action="store_true", help="a reduced grid, for a first look")
    ex.add_argument("--workers", type=int, default=2, help="local worker processes (default 2)")
    ex.set_defaults(handler=_guard(_experiment, "experiment"))

    cp = subparsers.add_parser(
        "compare", help="the aural servo against localize-then-move on the same scenarios"
    )
    cp.add_argument("--scenarios", help="comma-separated (default: all of them)")
    cp.add_argument("--methods", help="comma-separated (default: all of them)")
    cp.add_argument("--quick", action="store_true", help="one short episode per cell")
    cp.add_argument("--seed", type=int, help="the evaluation seed (default 2026)")
    cp.add_argument("--workers", type=int, default=2, help="local worker processes (default 2)")
    cp.add_argument("--scheduler", help="address of a Dask distributed scheduler")
    cp.add_argument("--out", type=Path, default=Path("out") / "compare", help="output directory")
    cp.add_argument("--no-plot", action="store_true", help="skip the figures")
    cp.add_argument("--from", dest="from_dir", type=Path, metavar="DIR",
                    help="write the report again from DIR/episodes.csv, running no episode "
                    "but the sample runs of the figure")  # fmt: skip
    cp.set_defaults(handler=_guard(_compare, "compare"))


def _guard(fn: Any, name: str) -> Any:
    def run(args: argparse.Namespace) -> int:
        from .schema import ScenarioError
        from .sweep import SweepError

        try:
            return fn(args)
        except (SweepError, ScenarioError) as exc:
            print(f"auralservo {name}: error: {exc}", file=sys.stderr)
            return 2
        except KeyboardInterrupt:
            out = getattr(args, "out", None)
            print(f"auralservo {name}: interrupted; finished episodes are kept in {out}/ "
                  "(--resume goes on from there)", file=sys.stderr)  # fmt: skip
            return 130

    return run


def build_sweep(args: argparse.Namespace):
    """The sweep that the arguments describe."""
    from .schema import load_scenario
    from .sweep import Sweep, SweepError, is_sweep_file, load_sweep, parse_vary

    axes = [parse_vary(text) for text in args.vary]
    if is_sweep_file(args.scenario):
        base = load_sweep(args.scenario)
    else:
        base = Sweep(load_scenario(args.scenario))
    scenario = base.scenario
    if args.engine:
        scenario = scenario.with_overrides(engine=args.engine)
    merged = {a.key: a for a in base.axes}
    for axis in axes:
        merged[axis.key] = axis
    start = dict(base.start)
    if args.distance is not None:
        start["distance"] = args.distance
    if args.bearing is not None:
        start["bearing_deg"] = args.bearing
    for flag, value in (("--starts", args.starts), ("--repeats", args.repeats)):
        if value is not None and value < 0:
            raise SweepError(f"{flag}: must be >= 0, got {value}")
    return Sweep(
        scenario,
        tuple(merged.values()),
        starts=base.starts if args.starts is None else args.starts,
        repeats=base.repeats if args.repeats is None else args.repeats,
        seed=base.seed if args.seed is None else args.seed,
        start=start,
        distance_tol=base.distance_tol if args.distance_tol is None else args.distance_tol,
        bearing_tol_deg=base.bearing_tol_deg if args.bearing_tol is None else args.bearing_tol,
        name=base.name,
    ).checked()


def _sweep(args: argparse.Namespace) -> int:
    from .sweep import run_sweep

    sweep = build_sweep(args)
    result = run_sweep(sweep, args.out, workers=args.workers, scheduler=args.scheduler,
                       resume=args.resume)  # fmt: skip
    if not args.no_plot:
        from .figures import sweep_figures

        sweep_figures(result, args.out)
    n = len(result.rows)
    ok = sum(r["converged"] == "true" for r in result.rows)
    print(f"{sweep.name or sweep.scenario.name}: {n} episodes ({result.ran} run now) in "
          f"{result.seconds:.1f} s; {ok} converged (within {100 * sweep.distance_tol:g} % and "
          f"{sweep.bearing_tol_deg:g} deg). Outputs in {args.out}/")  # fmt: skip
    return 0


def _experiment(args: argparse.Namespace) -> int:
    from .paper import run_experiment

    out = args.out if args.out is not None else Path("out") / "experiments" / args.name
    t0 = time.perf_counter()
    report = run_experiment(args.name, out, engine=args.engine, quick=args.quick,
                            workers=args.workers)  # fmt: skip
    seconds = time.perf_counter() - t0
    print(report.headline)
    print(f"{args.name}: {report.episodes} episodes in {seconds:.1f} s "
          f"({report.episodes / seconds:.1f} episodes/s). Report: {out}/report.md")
    return 0


def _compare(args: argparse.Namespace) -> int:
    from .compare import EVAL_SEED, run_compare, write_report

    def names(text: str | None) -> list[str] | None:
        return None if text is None else [t.strip() for t in text.split(",") if t.strip()]

    if args.from_dir is not None:
        from .compare import report_from

        result = report_from(args.from_dir / "episodes.csv", quick=args.quick,
                             seed=EVAL_SEED if args.seed is None else args.seed)  # fmt: skip
    else:
        result = run_compare(names(args.scenarios), names(args.methods), quick=args.quick,
                             seed=EVAL_SEED if args.seed is None else args.seed,
                             workers=args.workers, scheduler=args.scheduler)  # fmt: skip
    report = write_report(result, args.out, figures=not args.no_plot)
    print(f"compare: {len(result.rows)} episodes ({len(result.methods)} methods, "
          f"{len(result.scenarios)} scenarios) in {result.seconds:.1f} s. Report: {report}")
    return 0
