"""Sweeps: a scenario run over a grid of values, start poses and repeats, in parallel.

A :class:`Sweep` is a base scenario, the axes of its grid (dotted scenario keys such as
``environment.zones.0.rt60``, or the start keys ``start.distance`` and
``start.bearing_deg``), a number of start poses and repeats, a seed and the success metric.
Every episode's seed comes from the sweep's seed and the episode's index by
:class:`numpy.random.SeedSequence`, and start pose ``j`` from the sweep's seed and ``j``,
so the table is the same whatever the number of workers and the order in which episodes
finish. Episodes run through joblib locally (results consumed as they finish) or on a Dask
distributed cluster (``client.map`` + ``as_completed``), in batches.

:func:`run_sweep` appends one row per episode to ``episodes.csv`` and flushes it as
episodes finish; with ``resume=True`` it goes on from what an interrupted sweep left,
redoing none. At the end it writes the table sorted by episode, ``summary.csv`` (one row per
grid cell: means, spreads, success rate with a 95 % Wilson interval) and ``sweep.toml``,
the resolved sweep that reproduces it.
"""

from __future__ import annotations

import copy
import csv
import io
import itertools
import logging
import math
import os
import sys
import tomllib
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..simulation.results import BEARING_TOL_DEG, DISTANCE_TOL, RunResult
from .schema import Scenario, ScenarioError, load_scenario, parse_scenario

__all__ = [
    "Axis",
    "Sweep",
    "SweepError",
    "SweepResult",
    "START_KEYS",
    "EPISODE_COLUMNS",
    "load_sweep",
    "dump_sweep",
    "parse_values",
    "parse_vary",
    "run_episode",
    "run_episode_result",
    "run_batch",
    "run_sweep",
    "summarise",
    "wilson_interval",
]

log = logging.getLogger(__name__)

#: Keys of the start-pose region, which a sweep may vary like scenario keys: the distance
#: from the microphone midpoint to the source (m), and the source's bearing seen from the
#: robot (degrees, counter-clockwise from forward). Each is a number or a [low, high] range.
START_KEYS = ("start.distance", "start.bearing_deg")

#: The per-episode columns, after the grid's own keys (which follow ``cell``).
EPISODE_COLUMNS = (
    "start", "repeat", "seed", "x0", "y0", "theta0", "start_distance_m",
    "start_bearing_deg", "start_wall_m", "outcome", "outcome_time_s", "converged", "failed",
    "final_distance_m", "final_bearing_deg", "abs_final_bearing_deg", "final_wall_m",
    "features_converged", "mean_distance_second_half_m", "mean_abs_bearing_second_half_deg",
    "max_distance_m", "path_length_m", "path_before_front_m", "steps",
)  # fmt: skip

_STREAM_EPISODE, _STREAM_START = 0, 1


class SweepError(ValueError):
    """A sweep that cannot run; the message names the argument or key."""


@dataclass(frozen=True)
class Axis:
    """One axis of the grid: a dotted key and its values."""

    key: str
    values: tuple[Any, ...]


@dataclass(frozen=True)
class Sweep:
    """A grid of episodes over a base scenario (see the module docstring)."""

    scenario: Scenario
    axes: tuple[Axis, ...] = ()
    starts: int = 0
    repeats: int = 1
    seed: int = 0
    start: dict[str, Any] = field(
        default_factory=lambda: {"distance": [1.0, 3.0], "bearing_deg": [-180.0, 180.0]}
    )
    distance_tol: float = DISTANCE_TOL
    bearing_tol_deg: float = BEARING_TOL_DEG
    name: str = ""

    # -- the grid -----------------------------------------------------------------------
    @property
    def cells(self) -> list[tuple[Any, ...]]:
        return list(itertools.product(*(a.values for a in self.axes)))

    @property
    def per_cell(self) -> int:
        return max(self.starts, 1) * self.repeats

    def __len__(self) -> int:
        return len(self.cells) * self.per_cell

    def locate(self, index: int) -> tuple[int, int, int]:
        """Episode ``index`` -> (cell, start, repeat)."""
        cell, rest = divmod(index, self.per_cell)
        start, repeat = divmod(rest, self.repeats)
        return cell, start, repeat

    def episode_seed(self, index: int) -> int:
        """The scenario seed of episode ``index``: from the sweep's seed and the index."""
        seq = np.random.SeedSequence([self.seed, _STREAM_EPISODE], spawn_key=(index,))
        return int(seq.generate_state(1)[0])

    def cell_scenario(self, cell: int) -> tuple[Scenario, dict[str, Any]]:
        """The scenario of grid cell ``cell``, and its start region."""
        values = self.cells[cell]
        data = copy.deepcopy(self.scenario.data)
        region = copy.deepcopy(self.start)
        for axis, value in zip(self.axes, values):
            if axis.key in START_KEYS:
                region[axis.key.split(".", 1)[1]] = value
            else:
                set_dotted(data, axis.key, value)
        try:
            return parse_scenario(data, self.scenario.source_path), region
        except ScenarioError as exc:
            what = ", ".join(f"{a.key}={v!r}" for a, v in zip(self.axes, values))
            raise SweepError(f"{exc} (grid cell {what})") from None

    def validate(self) -> None:
        """Check every cell's scenario and start region; raises :class:`SweepError`."""
        if self.starts < 0:
            raise SweepError(f"--starts: must be >= 0, got {self.starts}")
        if self.repeats < 1:
            raise SweepError(f"--repeats: must be >= 1, got {self.repeats}")
        for i in range(len(self.cells)):
            _, region = self.cell_scenario(i)
            if self.starts:
                _range("start.distance", region.get("distance"), positive=True)
                _range("start.bearing_deg", region.get("bearing_deg"))

    # -- files --------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """The resolved sweep as a TOML-ready table (the base scenario in full)."""
        return {
            "sweep": {
                "name": self.name or self.scenario.name,
                "seed": self.seed,
                "starts": self.starts,
                "repeats": self.repeats,
                "distance_tol": self.distance_tol,
                "bearing_tol_deg": self.bearing_tol_deg,
                "start": copy.deepcopy(self.start),
                "vary": [{"key": a.key, "values": list(a.values)} for a in self.axes],
            },
            "scenario": copy.deepcopy(self.scenario.data),
        }

    @classmethod
    def from_dict(cls, table: dict[str, Any], source_path: str = "") -> Sweep:
        sw = table.get("sweep", {})
        if "scenario" not in table:
            raise SweepError("sweep file: missing the [scenario] table")
        known = {"name", "seed", "starts", "repeats", "distance_tol", "bearing_tol_deg",
                 "start", "vary"}  # fmt: skip
        unknown = sorted(set(sw) - known)
        if unknown:
            raise SweepError(f"sweep.{unknown[0]}: unknown key; valid keys: {sorted(known)}")
        scenario = scenario_from_table(table["scenario"], source_path)
        axes = tuple(Axis(str(v["key"]), tuple(v["values"])) for v in sw.get("vary", []))
        start = {"distance": [1.0, 3.0], "bearing_deg": [-180.0, 180.0], **sw.get("start", {})}
        sweep = cls(scenario, axes, starts=int(sw.get("starts", 0)),
                    repeats=int(sw.get("repeats", 1)), seed=int(sw.get("seed", 0)), start=start,
                    distance_tol=float(sw.get("distance_tol", DISTANCE_TOL)),
                    bearing_tol_deg=float(sw.get("bearing_tol_deg", BEARING_TOL_DEG)),
                    name=str(sw.get("name", "")))  # fmt: skip
        return sweep.checked()

    def checked(self) -> Sweep:
        for axis in self.axes:
            check_key(self.scenario, axis.key)
            if not axis.values:
                raise SweepError(f"--vary {axis.key}: no values")
        self.validate()
        return self

    @property
    def keys(self) -> tuple[str, ...]:
        return tuple(a.key for a in self.axes)

    @property
    def columns(self) -> tuple[str, ...]:
        return ("index", "cell", *self.keys, *EPISODE_COLUMNS)


def scenario_from_table(table: Any, source_path: str = "") -> Scenario:
    """A sweep file's ``[scenario]``: a full scenario table, a built-in's name, or a table
    with ``base`` (a built-in name or file) and dotted keys that override it."""
    if isinstance(table, str):
        return load_scenario(table)
    if isinstance(table, dict) and "base" in table:
        base = load_scenario(table["base"])
        data = copy.deepcopy(base.data)
        for key, value in table.items():
            if key != "base":
                set_dotted(data, key, value)
        return parse_scenario(data, base.source_path)
    return parse_scenario(table, source_path)


# -- dotted keys ----------------------------------------------------------------------------
def set_dotted(data: dict[str, Any], key: str, value: Any) -> None:
    """Set ``key`` (dotted; list items by index, ``environment.zones.0.rt60``) in ``data``.
    Only keys that exist may be set, except inside a kind table (signal, directivity,
    trajectory, gain, estimate), whose factory checks its own parameters."""
    parts = key.split(".")
    table: Any = data
    for depth, part in enumerate(parts):
        where = ".".join(parts[: depth + 1])
        last = depth == len(parts) - 1
        if isinstance(table, list):
            if not part.isdigit() or int(part) >= len(table):
                raise SweepError(f"{where}: no item {part} (the list has {len(table)} items)")
            if last:
                table[int(part)] = value
            else:
                table = table[int(part)]
        elif isinstance(table, dict):
            if part not in table and not (last and "kind" in table):
                valid = ", ".join(sorted(table))
                raise SweepError(f"{where}: unknown key; valid keys here: {valid}")
            if last:
                table[part] = value
            else:
                table = table[part]
        else:
            raise SweepError(f"{where}: {'.'.join(parts[:depth])} is a value, not a table")


def check_key(scenario: Scenario, key: str) -> None:
    """Raise :class:`SweepError` unless ``key`` names a scenario key or a start key."""
    if key in START_KEYS:
        return
    if key.startswith("start."):
        raise SweepError(f"{key}: unknown start key; valid: {', '.join(START_KEYS)}")
    data = copy.deepcopy(scenario.data)
    set_dotted(data, key, None)  # raises for an unknown key
    current: Any = scenario.data
    for part in key.split("."):
        current = current[int(part)] if isinstance(current, list) else current.get(part)
    if isinstance(current, dict) and "kind" not in current:
        raise SweepError(f"{key}: is a table; vary one of its keys: {', '.join(current)}")


def _range(key: str, value: Any, positive: bool = False) -> tuple[float, float]:
    if isinstance(value, int | float) and not isinstance(value, bool):
        lo = hi = float(value)
    elif isinstance(value, list | tuple) and len(value) == 2 and all(
        isinstance(v, int | float) and not isinstance(v, bool) for v in value
    ):
        lo, hi = float(value[0]), float(value[1])
    else:
        raise SweepError(f"{key}: expected a number or [low, high], got {value!r}")
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi:
        raise SweepError(f"{key}: expected finite low <= high, got {value!r}")
    if positive and lo <= 0:
        raise SweepError(f"{key}: must be > 0, got {value!r}")
    return lo, hi


# -- parsing --vary ---------------------------------------------------------------------------
def _split_top(text: str) -> list[str]:
    out, depth, cur = [], 0, []
    for ch in text:
        if ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        if ch == "," and depth == 0:
            out.append("".join(cur))
            cur = []
        else:
            cur.append(ch)
    out.append("".join(cur))
    return out


def parse_values(text: str) -> list[Any]:
    """``V1,V2,...``: each a TOML value (0.5, true, "name", [1, 2]); bare words are strings."""
    values = []
    for item in _split_top(text):
        item = item.strip()
        if not item:
            raise SweepError(f"--vary: empty value in {text!r}")
        try:
            values.append(tomllib.loads(f"v = {item}")["v"])
        except tomllib.TOMLDecodeError:
            if any(c in item for c in "[]{}=\"'"):
                raise SweepError(f"--vary: cannot read the value {item!r}") from None
            values.append(item)
    return values


def parse_vary(text: str) -> Axis:
    """``KEY=V1,V2,...`` -> :class:`Axis`."""
    key, sep, values = text.partition("=")
    key = key.strip()
    if not sep or not key or not values.strip():
        raise SweepError(f"--vary: expected KEY=V1,V2,..., got {text!r}")
    return Axis(key, tuple(parse_values(values)))


# -- files ------------------------------------------------------------------------------------
def dump_sweep(sweep: Sweep, path: str | Path) -> Path:
    """Write the resolved sweep as TOML: ``auralservo sweep FILE --out DIR`` reproduces it."""
    path = Path(path)
    path.write_text(_toml(sweep))
    return path


def load_sweep(path: str | Path) -> Sweep:
    """Read a sweep file (``[sweep]`` and ``[scenario]``, a table or a built-in's name)."""
    path = Path(path)
    try:
        table = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise SweepError(f"{path}: not valid TOML: {exc}") from None
    return Sweep.from_dict(table, str(path))


def is_sweep_file(path: str | Path) -> bool:
    path = Path(path)
    if not path.is_file():
        return False
    try:
        return "sweep" in tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError:
        return False


# -- one episode ----------------------------------------------------------------------------
def _wall_distance(zones: Sequence[Any], xy: np.ndarray) -> float:
    """Distance from ``xy`` to the nearest wall of the zone(s) holding it; NaN in free field."""
    best = math.nan
    for z in zones:
        x0, y0 = z.origin
        x1, y1 = x0 + z.size[0], y0 + z.size[1]
        if x0 <= xy[0] <= x1 and y0 <= xy[1] <= y1:
            d = min(xy[0] - x0, x1 - xy[0], xy[1] - y0, y1 - xy[1])
            best = d if math.isnan(best) else max(best, d)
    return best


def _draw_start(build: Any, region: dict[str, Any], rng: np.random.Generator) -> list[float]:
    """A start pose whose microphone midpoint is at the region's distance from the source
    (at t = 0), with the source at the region's bearing, inside the workspace."""
    d_lo, d_hi = _range("start.distance", region.get("distance"), positive=True)
    b_lo, b_hi = _range("start.bearing_deg", region.get("bearing_deg"))
    src = np.asarray(build.source.trajectory.position(0.0), dtype=float)
    offset = build.mics.offset
    for _ in range(2000):
        dist, phi = rng.uniform(d_lo, d_hi), rng.uniform(-math.pi, math.pi)
        bearing = math.radians(rng.uniform(b_lo, b_hi))
        m = src + dist * np.array([math.cos(phi), math.sin(phi)])
        to_source = math.atan2(src[1] - m[1], src[0] - m[0])
        theta = math.atan2(math.sin(to_source - bearing), math.cos(to_source - bearing))
        pose = np.array([m[0] - offset * math.cos(theta), m[1] - offset * math.sin(theta), theta])
        if build.inside is None or build.inside(pose):
            return pose.tolist()
    raise SweepError(
        f"start.distance: no start pose at {region.get('distance')} m from the source "
        f"(bearing {region.get('bearing_deg')} deg) inside the workspace"
    )


def _episode_scenario(sweep: Sweep, index: int) -> Scenario:
    from .build import ScenarioBuild

    cell, start, _ = sweep.locate(index)
    scenario, region = sweep.cell_scenario(cell)
    overrides: dict[str, Any] = {"seed": sweep.episode_seed(index)}
    if sweep.starts:
        seq = np.random.SeedSequence([sweep.seed, _STREAM_START], spawn_key=(start,))
        overrides["robot.start"] = _draw_start(
            ScenarioBuild(scenario), region, np.random.default_rng(seq)
        )
    return scenario.with_overrides(**overrides)


def run_episode_result(sweep: Sweep, index: int) -> tuple[Scenario, RunResult]:
    """Run episode ``index``: its scenario and its :class:`RunResult`."""
    from .build import ScenarioBuild

    scenario = _episode_scenario(sweep, index)
    return scenario, ScenarioBuild(scenario).run()


def _path_before_front(result: RunResult) -> float:
    """Path length driven (wheel axis) until the source first comes within 90 degrees of
    forward; the whole path if it never does."""
    steps = np.hypot(*np.diff(result.pose[:, :2], axis=0).T)
    front = np.flatnonzero(np.abs(result.bearing_deg) < 90.0)
    upto = len(steps) if not len(front) else int(front[0])
    return float(steps[:upto].sum())


def episode_row(sweep: Sweep, index: int, scenario: Scenario, result: RunResult) -> dict:
    """The row of ``episodes.csv`` for one finished episode."""
    from .build import build_environment

    cell, start, repeat = sweep.locate(index)
    env = build_environment(scenario)
    zones = env.zones if env is not None else ()
    mid = result.mic_midpoint
    dt, bt = sweep.distance_tol, sweep.bearing_tol_deg
    outcome = result.judge(dt, bt)
    summary = result.summary()
    x0, y0, th0 = scenario["robot"]["start"]
    row: dict[str, Any] = {"index": index, "cell": cell}
    row.update({a.key: v for a, v in zip(sweep.axes, sweep.cells[cell])})
    row.update({
        "start": start, "repeat": repeat, "seed": scenario["seed"],
        "x0": x0, "y0": y0, "theta0": th0,
        "start_distance_m": float(result.distance[0]),
        "start_bearing_deg": float(result.bearing_deg[0]),
        "start_wall_m": _wall_distance(zones, mid[0]),
        "outcome": outcome.kind, "outcome_time_s": outcome.time,
        "converged": outcome.kind == "converged",
        "failed": "+".join(result.failed_conditions(dt, bt)),
        "final_distance_m": result.final_distance,
        "final_bearing_deg": result.final_bearing_deg,
        "abs_final_bearing_deg": abs(result.final_bearing_deg),
        "final_wall_m": _wall_distance(zones, mid[-1]),
        "features_converged": result.features_converged(),
        "mean_distance_second_half_m": summary["mean_distance_second_half_m"],
        "mean_abs_bearing_second_half_deg": summary["mean_abs_bearing_second_half_deg"],
        "max_distance_m": float(result.distance.max()),
        "path_length_m": float(np.hypot(*np.diff(result.pose[:, :2], axis=0).T).sum()),
        "path_before_front_m": _path_before_front(result),
        "steps": len(result),
    })  # fmt: skip
    return row


def run_episode(sweep: Sweep, index: int) -> dict[str, Any]:
    """Run episode ``index`` and return its row."""
    scenario, result = run_episode_result(sweep, index)
    return episode_row(sweep, index, scenario, result)


_SWEEPS: dict[int, Sweep] = {}


def run_batch(payload: dict[str, Any], indices: Sequence[int]) -> list[dict[str, Any]]:
    """Run the episodes ``indices`` of the sweep ``payload`` (:meth:`Sweep.to_dict`): the
    task that a joblib or Dask worker runs. Rows come back in the order of ``indices``.

    A payload with a ``"method"`` key runs that method of :mod:`.methods` instead of the
    scenario's own servo (``auralservo compare``), built by ``payload["factory"]`` when
    given (so that methods registered in the parent process run in workers too)."""
    key = hash(repr({k: v for k, v in payload.items() if k != "factory"}))
    sweep = _SWEEPS.get(key)
    if sweep is None:
        sweep = _SWEEPS[key] = Sweep.from_dict(payload)
    if "method" in payload:
        from .compare import run_method_episode

        factory = payload.get("factory")
        return [run_method_episode(sweep, payload["method"], i, factory=factory)
                for i in indices]  # fmt: skip
    return [run_episode(sweep, i) for i in indices]


# -- the table ------------------------------------------------------------------------------
def _cell(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | np.integer):
        return str(int(value))
    if isinstance(value, float | np.floating):
        return repr(float(value))
    if value is None:
        return ""
    if isinstance(value, str):
        return value
    import json

    return json.dumps(value)


def _format(row: dict[str, Any], columns: Sequence[str]) -> list[str]:
    return [_cell(row.get(c)) for c in columns]


def _read_rows(path: Path, columns: Sequence[str]) -> tuple[list[list[str]], bool]:
    """Complete rows of ``path`` (a torn last line is dropped) and whether it was torn."""
    text = path.read_text()
    torn = bool(text) and not text.endswith("\n")
    if torn:
        text = text[: text.rfind("\n") + 1]
    rows = list(csv.reader(io.StringIO(text)))
    if not rows:
        return [], torn
    if tuple(rows[0]) != tuple(columns):
        raise SweepError(f"--resume: {path} has other columns than this sweep")
    good = [r for r in rows[1:] if len(r) == len(columns)]
    return good, torn or len(good) != len(rows) - 1


def _write_rows(path: Path, columns: Sequence[str], rows: Iterable[list[str]]) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    with tmp.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(columns)
        writer.writerows(rows)
    os.replace(tmp, path)


def wilson_interval(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """The Wilson score interval of a success rate (95 % by default)."""
    if n == 0:
        return math.nan, math.nan
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z / denom * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    lo = 0.0 if successes == 0 else max(0.0, centre - half)
    hi = 1.0 if successes == n else min(1.0, centre + half)
    return lo, hi


def _float(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        return math.nan


def _stats(values: list[float]) -> tuple[float, float]:
    v = np.array([x for x in values if math.isfinite(x)])
    if not len(v):
        return math.nan, math.nan
    return float(v.mean()), float(v.std(ddof=1)) if len(v) > 1 else 0.0


def summarise(sweep: Sweep, rows: Sequence[dict[str, str]]) -> list[dict[str, Any]]:
    """One row per grid cell: counts of each outcome and of each failed condition, the
    success rate with its 95 % Wilson interval, means and standard deviations."""
    by_cell: dict[int, list[dict[str, str]]] = {}
    for r in rows:
        by_cell.setdefault(int(r["cell"]), []).append(r)
    out = []
    for cell, values in enumerate(sweep.cells):
        rs = by_cell.get(cell, [])
        n = len(rs)
        ok = sum(r["converged"] == "true" for r in rs)
        lo, hi = wilson_interval(ok, n)
        row: dict[str, Any] = {"cell": cell}
        row.update({a.key: v for a, v in zip(sweep.axes, values)})
        row.update({
            "episodes": n, "converged": ok, "success_rate": ok / n if n else math.nan,
            "success_lo95": lo, "success_hi95": hi,
            "collision": sum(r["outcome"] == "collision" for r in rs),
            "timeout": sum(r["outcome"] == "timeout" for r in rs),
            "failed_distance": sum(r["failed"] == "distance" for r in rs),
            "failed_bearing": sum(r["failed"] == "bearing" for r in rs),
            "failed_both": sum(r["failed"] == "distance+bearing" for r in rs),
        })  # fmt: skip
        for name in ("abs_final_bearing_deg", "final_bearing_deg", "final_distance_m",
                     "mean_distance_second_half_m", "path_before_front_m", "max_distance_m",
                     "start_wall_m", "final_wall_m"):  # fmt: skip
            mean, std = _stats([_float(r[name]) for r in rs])
            row[f"{name}_mean"], row[f"{name}_std"] = mean, std
        times = [_float(r["outcome_time_s"]) for r in rs if r["converged"] == "true"]
        row["settling_time_s_mean"] = _stats(times)[0]
        out.append(row)
    return out


def write_summary(path: Path, summary: Sequence[dict[str, Any]]) -> Path:
    columns = list(summary[0]) if summary else ["cell"]
    _write_rows(path, columns, (_format(r, columns) for r in summary))
    return path


# -- running ----------------------------------------------------------------------------------
@dataclass
class SweepResult:
    """A finished sweep: its rows (sorted by episode, as strings, as in the CSV), the
    summary by cell, where it was written and how many episodes ran in this call."""

    sweep: Sweep
    rows: list[dict[str, str]]
    summary: list[dict[str, Any]]
    out: Path | None
    ran: int
    seconds: float


def _batches(todo: Sequence[int], workers: int, batch: int | None) -> list[list[int]]:
    if batch is None:
        batch = max(1, min(32, math.ceil(len(todo) / max(1, 6 * workers))))
    return [list(todo[i : i + batch]) for i in range(0, len(todo), batch)]


def _local(payload: dict, batches: list[list[int]], workers: int) -> Iterator[list[dict]]:
    if workers == 1:
        for b in batches:
            yield run_batch(payload, b)
        return
    from joblib import Parallel, delayed, parallel_config

    with parallel_config(backend="loky", inner_max_num_threads=1):  # OMP_NUM_THREADS=1
        yield from Parallel(n_jobs=workers, return_as="generator_unordered")(
            delayed(run_batch)(payload, b) for b in batches
        )


def _dask(payload: dict, batches: list[list[int]], scheduler: Any) -> Iterator[list[dict]]:
    from dask.distributed import Client, as_completed

    own = isinstance(scheduler, str)
    client = Client(scheduler) if own else scheduler
    try:
        client.run(os.environ.__setitem__, "OMP_NUM_THREADS", "1")
        shared = client.scatter(payload, broadcast=True)
        futures = client.map(run_batch, [shared] * len(batches), batches, pure=False)
        for _, rows in as_completed(futures, with_results=True):
            yield rows
    finally:
        if own:
            client.close()


def run_sweep(
    sweep: Sweep,
    out: str | Path | None = None,
    *,
    workers: int = 1,
    scheduler: Any = None,
    resume: bool = False,
    progress: bool | None = None,
    batch: int | None = None,
    on_row: Callable[[dict[str, Any]], None] | None = None,
) -> SweepResult:
    """Run every episode of ``sweep``; with ``out``, write the table as episodes finish.

    ``workers`` local processes (joblib), or a Dask ``scheduler`` (an address, or a
    ``Client``). ``resume`` goes on from ``out/episodes.csv``, which must belong to the same
    sweep. ``progress``: a tqdm bar; by default only when stderr is a terminal.
    """
    import time

    t0 = time.perf_counter()
    sweep.checked()
    columns = sweep.columns
    done: dict[int, list[str]] = {}
    path = None
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        path = out / "episodes.csv"
        resolved = out / "sweep.toml"
        if resume:
            if not resolved.is_file():
                raise SweepError(f"--resume: {resolved} not found; nothing to resume")
            old = tomllib.loads(resolved.read_text())
            new = tomllib.loads(_toml(sweep))
            if old != new:
                diff = _first_difference(old, new)
                raise SweepError(f"--resume: {out} holds a different sweep (it differs at {diff})")
            if path.is_file():
                rows, torn = _read_rows(path, columns)
                done = {int(r[0]): r for r in rows}
                if torn:
                    _write_rows(path, columns, done.values())
        elif path.is_file() and path.stat().st_size:
            raise SweepError(
                f"--out: {out} already holds a sweep; pass --resume to go on with it, or choose "
                "another directory"
            )
        resolved.write_text(_toml(sweep))
        if not path.is_file() or not path.stat().st_size:
            _write_rows(path, columns, [])
    todo = [i for i in range(len(sweep)) if i not in done]
    payload = sweep.to_dict()
    if workers < 1:
        raise SweepError(f"--workers: must be >= 1, got {workers}")
    batches = _batches(todo, 1 if workers == 1 and scheduler is None else workers, batch)
    stream = _dask(payload, batches, scheduler) if scheduler is not None else _local(
        payload, batches, workers
    )  # fmt: skip
    show = sys.stderr.isatty() if progress is None else progress
    from tqdm import tqdm

    bar = tqdm(total=len(sweep), initial=len(done), disable=not show, unit="episode",
               desc=sweep.name or sweep.scenario.name, file=sys.stderr)  # fmt: skip
    fh = path.open("a", newline="") if path is not None else None
    writer = csv.writer(fh) if fh is not None else None
    try:
        for rows in stream:
            for row in rows:
                cells = _format(row, columns)
                done[int(row["index"])] = cells
                if writer is not None:
                    writer.writerow(cells)
                if on_row is not None:
                    on_row(row)
            if fh is not None:
                fh.flush()
            bar.update(len(rows))
    finally:
        bar.close()
        if fh is not None:
            fh.close()
    ordered = [done[i] for i in sorted(done)]
    if path is not None:
        _write_rows(path, columns, ordered)  # the finished table, sorted by episode
    table = [dict(zip(columns, r)) for r in ordered]
    summary = summarise(sweep, table)
    if out is not None:
        write_summary(out / "summary.csv", summary)
    return SweepResult(sweep, table, summary, out, len(todo), time.perf_counter() - t0)


def _toml(sweep: Sweep) -> str:
    import tomli_w

    return "# Resolved sweep: it reproduces the table\n" + tomli_w.dumps(sweep.to_dict())


def _first_difference(a: Any, b: Any, path: str = "") -> str:
    if isinstance(a, dict) and isinstance(b, dict):
        for k in list(a) + [k for k in b if k not in a]:
            if a.get(k) != b.get(k):
                return _first_difference(a.get(k), b.get(k), f"{path}.{k}" if path else k)
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for i, (x, y) in enumerate(zip(a, b)):
            if x != y:
                return _first_difference(x, y, f"{path}.{i}")
    return path or "the top level"
