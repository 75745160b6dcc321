"""The ``auralservo`` command line: ``simulate`` and ``scenarios``."""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import os
import shutil
import signal
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

from .experiments.schema import ENGINES

__all__ = ["main", "DEFAULT_SCENARIO", "check_out_dir", "RunOutputs", "UsageError"]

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
    sim.add_argument("--out", default="out", help="output directory (default: out)")
    sim.add_argument("--seed", type=int, help="override the scenario's seed")
    sim.add_argument("--duration", type=float, help="override the duration in s")
    sim.add_argument("--engine", choices=ENGINES, help="override")
    sim.add_argument("--start", type=_parse_pose, help="override the start pose: x,y,theta")
    sim.add_argument("--no-plot", action="store_true", help="skip the figures")
    lst = sub.add_parser("scenarios", help="list the built-in scenarios")
    lst.add_argument("--schema", action="store_true", help="print the scenario file schema")
    from .live.cli import register as register_live

    register_live(sub)  # devices, teach, run, replay
    from .experiments.cli import register as register_experiments

    register_experiments(sub)  # sweep, experiment
    from .experiments.validate_cli import register as register_validate

    register_validate(sub)  # validate
    return parser


class UsageError(Exception):
    """A command-line argument that cannot be used; the message names it."""


class Interrupted(BaseException):
    """SIGINT or SIGTERM arrived during a run; like KeyboardInterrupt, no ``except
    Exception`` on the way (NumPy has some) can turn it into another error."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


#: The files of a run in ``--out``; a new run removes all of them once it starts.
OUTPUTS = (
    "scenario.toml",
    "trajectory.csv",
    "summary.json",
    "trajectory.png",
    "features.png",
    "diagnostics.png",
)
#: Prefix of the folder inside ``--out`` where a running run writes its files.
STAGING_PREFIX = ".run-"


def check_out_dir(text: str | os.PathLike[str]) -> Path:
    """``--out`` as a path; :class:`UsageError` unless it is, or can be made, a writable
    directory. Nothing is created: the nearest existing folder is probed with an anonymous
    file."""
    if not os.fspath(text).strip():
        raise UsageError("--out: empty path; give a directory")
    out = Path(text).expanduser()
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out: {out} exists and is not a directory")
    existing = out
    while not existing.exists():
        if existing.parent == existing:
            break
        existing = existing.parent
    if not existing.is_dir():
        raise UsageError(f"--out: {out} lies under {existing}, which is a file")
    try:
        with tempfile.TemporaryFile(dir=existing):
            pass
    except OSError as exc:
        why = exc.strerror or type(exc).__name__
        raise UsageError(f"--out: cannot write in {existing} ({why})") from None
    return out


def _write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path``: complete or absent, never torn."""
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


class RunOutputs:
    """The files of one run in ``out``, written so that a failed run destroys nothing.

    Nothing in ``out`` changes until the run's first step (everything before it,
    validating and building the run, may still fail). Then the run's files go to a
    staging folder ``out/.run-XXXX``; the older run's files are removed, the scenario and an
    incomplete ``summary.json`` are moved in, and the trajectory is streamed row by row.
    When the run ends, or is interrupted, the trajectory moves in and ``summary.json``
    says whether the run is complete. Every file is written whole, then renamed.
    """

    def __init__(self, out: Path, scenario) -> None:
        self.out = out
        self.scenario = scenario
        self.staging: Path | None = None
        self.log = None
        self.steps = 0
        self.time_reached: float | None = None
        self.complete = False
        self.in_step = False
        self.pending: int | None = None

    @property
    def started(self) -> bool:
        return self.staging is not None

    def __call__(self, *args, **kwargs) -> None:
        """``on_step`` of the run: starts the outputs at the first step, logs each row."""
        self.in_step = True  # a signal now waits until the row and its count are written
        try:
            if not self.started:
                self.start()
            self.log(*args, **kwargs)
            self.steps += 1
            t = args[0] if args else None
            if isinstance(t, int | float) and not isinstance(t, bool):
                self.time_reached = float(t)
            else:
                self.time_reached = (self.steps - 1) * self.scenario["dt"]
        finally:
            self.in_step = False
        if self.pending is not None:
            raise Interrupted(self.pending)

    def start(self) -> None:
        from .experiments.schema import dump_scenario
        from .simulation.runlog import TrajectoryLog

        self.out.mkdir(parents=True, exist_ok=True)
        self.staging = Path(tempfile.mkdtemp(prefix=STAGING_PREFIX, dir=self.out))
        dump_scenario(self.scenario, self.staging / "scenario.toml")
        self.log = TrajectoryLog(self.staging / "trajectory.csv")
        for name in OUTPUTS:  # the older run's files
            (self.out / name).unlink(missing_ok=True)
        for old in self.out.glob(f"{STAGING_PREFIX}*"):  # a killed run's partial files
            if old != self.staging and old.is_dir():
                shutil.rmtree(old, ignore_errors=True)
        os.replace(self.staging / "scenario.toml", self.out / "scenario.toml")
        self._summary({"complete": False, "running": True,
                       "partial_trajectory": f"{self.staging.name}/trajectory.csv"})  # fmt: skip

    def _summary(self, fields: dict) -> None:
        data = {"scenario": self.scenario.name, **fields}
        _write_atomic(self.out / "summary.json", json.dumps(data, indent=2) + "\n")

    def _move_trajectory(self) -> None:
        self.log.close()
        os.replace(self.staging / "trajectory.csv", self.out / "trajectory.csv")

    def finish(self, summary: dict) -> None:
        """The run completed: its trajectory, then ``summary.json`` with complete = true."""
        if not self.started:  # a run that never called on_step
            self.start()
        with _signals_held():
            self._move_trajectory()
            self._summary({"complete": True, **summary})
            self.complete = True

    def stop(self, reason: str) -> None:
        """The run stopped early: keep what it wrote, marked incomplete with the time reached."""
        if not self.started or self.complete:
            return
        with _signals_held():
            self._move_trajectory()
            self._summary({"complete": False, "stopped_by": reason, "steps": self.steps,
                           "time_reached_s": self.time_reached})  # fmt: skip
            self.clean()

    def save_figure(self, fig, name: str) -> None:
        from .viz import save_figure

        save_figure(fig, self.staging / name)
        os.replace(self.staging / name, self.out / name)

    def clean(self) -> None:
        if self.staging is not None:
            shutil.rmtree(self.staging, ignore_errors=True)


@contextlib.contextmanager
def _signal_handler(handler):
    """``handler`` for SIGINT and SIGTERM while the block runs, the previous ones after it.
    Off the main thread, where signals cannot be handled, nothing changes."""
    try:
        previous = {s: signal.signal(s, handler) for s in _SIGNALS}
    except ValueError:  # not the main thread
        yield
        return
    try:
        yield
    finally:
        for s, old in previous.items():
            signal.signal(s, old)


@contextlib.contextmanager
def _signals_held():
    """Defer SIGINT and SIGTERM while files are moved into place."""
    held: list[int] = []
    try:
        with _signal_handler(lambda n, _f: held.append(n)):
            yield
    finally:
        if held:
            raise Interrupted(held[0])


_SIGNALS = (signal.SIGINT, signal.SIGTERM)
#: Exit statuses of an interrupted run: 128 + the signal's number.
EXIT_STATUS = {signal.SIGINT: 130, signal.SIGTERM: 143}


@contextlib.contextmanager
def _interruptible(outputs: RunOutputs):
    """Turn SIGINT and SIGTERM into :class:`Interrupted` for the duration of a run (at the
    end of the step being logged, if any, so that the log and its count agree)."""

    def handler(signum: int, _frame) -> None:
        if outputs.in_step:
            outputs.pending = signum
        else:
            raise Interrupted(signum)

    with _signal_handler(handler):
        yield


def _simulate(args: argparse.Namespace) -> int:
    from .experiments.build import build_environment, run_scenario
    from .experiments.schema import load_scenario

    out = check_out_dir(args.out)
    scenario = load_scenario(args.scenario)
    overrides = {
        key: value
        for key, value in (("seed", args.seed), ("duration", args.duration),
                           ("engine", args.engine), ("robot.start", args.start))
        if value is not None
    }  # fmt: skip
    if overrides:
        scenario = scenario.with_overrides(**overrides)
    outputs = RunOutputs(out, scenario)
    try:
        with _interruptible(outputs):
            try:
                result = run_scenario(scenario, on_step=outputs)
                summary = result.summary()
                outputs.finish(summary)
            except Interrupted as exc:
                outputs.stop(str(exc))
                if outputs.complete:
                    where = f"as the run completed; its outputs are complete in {out}/"
                elif outputs.started:
                    where = (f"at t = {outputs.time_reached:.2f} s; the outputs in {out}/ are "
                             "marked incomplete (summary.json)")  # fmt: skip
                else:
                    where = f"before the run started; {out}/ is untouched"
                print(f"auralservo: interrupted by {exc} {where}", file=sys.stderr)
                return EXIT_STATUS[exc.signum]
            except BaseException as exc:
                outputs.stop(type(exc).__name__)
                raise
            try:
                if not args.no_plot:
                    env = build_environment(scenario)
                    rooms = env.zones if env is not None else ()
                    outputs.save_figure(
                        result.plot("trajectory", rooms=rooms, title=scenario.name),
                        "trajectory.png",
                    )
                    outputs.save_figure(result.plot("features"), "features.png")
                    outputs.save_figure(result.plot("diagnostics"), "diagnostics.png")
            except Interrupted as exc:
                print(f"auralservo: interrupted by {exc} while drawing the figures; the run "
                      f"is complete in {out}/", file=sys.stderr)  # fmt: skip
                return EXIT_STATUS[exc.signum]
    finally:
        outputs.clean()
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
    except (ScenarioError, UsageError) as exc:
        print(f"auralservo: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # before the run's own handlers were installed
        print("auralservo: interrupted", file=sys.stderr)
        return EXIT_STATUS[signal.SIGINT]


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
