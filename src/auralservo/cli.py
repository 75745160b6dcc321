"""The ``auralservo`` command line: ``simulate`` and ``scenarios``."""

from __future__ import annotations

import argparse
import json
import logging
import sys
from collections.abc import Sequence
from pathlib import Path

__all__ = ["main", "DEFAULT_SCENARIO"]

#: What ``auralservo simulate`` runs without a scenario argument.
DEFAULT_SCENARIO = "paper-positioning"


def _parse_pose(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected x,y,theta, got {text!r}") from None
    if len(values) != 3:
        raise argparse.ArgumentTypeError(f"expected x,y,theta, got {text!r}")
    return values


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="auralservo", description="Audio-based robot control from ILD and sound energy."
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress")
    sub = parser.add_subparsers(dest="command", required=True)
    sim = sub.add_parser("simulate", help="run a scenario in closed loop")
    sim.add_argument(
        "scenario", nargs="?", default=DEFAULT_SCENARIO,
        help=f"a TOML file or a built-in name (default: {DEFAULT_SCENARIO})",
    )  # fmt: skip
    sim.add_argument("--out", type=Path, default=Path("out"), help="output directory")
    sim.add_argument("--seed", type=int, help="override the scenario's seed")
    sim.add_argument("--duration", type=float, help="override the duration in s")
    sim.add_argument("--engine", choices=("freefield", "energy", "signal"), help="override")
    sim.add_argument("--start", type=_parse_pose, help="override the start pose: x,y,theta")
    sim.add_argument("--no-plot", action="store_true", help="skip the figures")
    lst = sub.add_parser("scenarios", help="list the built-in scenarios")
    lst.add_argument("--schema", action="store_true", help="print the scenario file schema")
    from .live.cli import register as register_live

    register_live(sub)  # devices, teach, run, replay
    from .experiments.cli import register as register_experiments

    register_experiments(sub)  # sweep, experiment
    return parser


def _simulate(args: argparse.Namespace) -> int:
    from .experiments.build import build_environment, run_scenario
    from .experiments.schema import dump_scenario, load_scenario
    from .simulation.runlog import TrajectoryLog

    scenario = load_scenario(args.scenario)
    overrides = {
        key: value
        for key, value in (("seed", args.seed), ("duration", args.duration),
                           ("engine", args.engine), ("robot.start", args.start))
        if value is not None
    }  # fmt: skip
    if overrides:
        scenario = scenario.with_overrides(**overrides)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    for stale in ("summary.json", "trajectory.png", "features.png"):  # from an earlier run
        (out / stale).unlink(missing_ok=True)
    dump_scenario(scenario, out / "scenario.toml")
    with TrajectoryLog(out / "trajectory.csv") as log:
        result = run_scenario(scenario, on_step=log)
    summary = result.summary()
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    if not args.no_plot:
        from .viz import save_figure

        env = build_environment(scenario)
        rooms = env.zones if env is not None else ()
        save_figure(result.plot("trajectory", rooms=rooms, title=scenario.name),
                    out / "trajectory.png")  # fmt: skip
        save_figure(result.plot("features"), out / "features.png")
    verdict = "converged" if summary["converged"] else "did NOT converge"
    if "collision_time" in summary:
        verdict += f" (hit a wall at t = {summary['collision_time']:.2f} s)"
    desired = summary["desired_distance_m"]
    wanted = f" (desired {desired:.3f} m)" if desired is not None else ""
    print(
        f"{scenario.name}: {verdict} in {summary['steps']} steps; "
        f"final distance {summary['final_distance_m']:.3f} m{wanted}, "
        f"bearing {summary['final_bearing_deg']:+.2f} deg; second half: mean distance "
        f"{summary['mean_distance_second_half_m']:.2f} m, mean |bearing| "
        f"{summary['mean_abs_bearing_second_half_deg']:.1f} deg. Outputs in {out}/"
    )
    return 0


def _scenarios(schema: bool) -> int:
    from .experiments.schema import builtin_scenarios, schema_markdown

    if schema:
        print(schema_markdown(), end="")
        return 0
    for name, description in builtin_scenarios().items():
        marker = " (default)" if name == DEFAULT_SCENARIO else ""
        print(f"{name}{marker}: {description}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING)
    from .experiments.schema import ScenarioError

    if getattr(args, "handler", None) is not None:
        return args.handler(args)
    try:
        if args.command == "simulate":
            return _simulate(args)
        return _scenarios(args.schema)
    except ScenarioError as exc:
        print(f"auralservo: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
