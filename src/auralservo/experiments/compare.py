"""``auralservo compare``: every method on the same scenarios, with the same metric.

Scenarios (:data:`SCENARIOS`) are sweeps: a base scenario, a grid, start poses drawn from a
seed. Every method (:data:`~auralservo.experiments.methods.METHODS`) runs the same
episodes: same start poses, same seeds, same world and the same driver
(:func:`auralservo.loop.drive`). Episodes run in parallel through the sweep machinery
(joblib locally, or a Dask scheduler), and each scenario's table gives, per method: the
success rate with its 95 % Wilson interval, the outcomes, the final distance and bearing
errors, the time to converge, the path length, for moving sources the mean errors while
the source moves, and the CPU time of one control step on the same 2560 x 2 audio blocks
(:func:`step_costs`: the features and the law, or the localization and the controller).

Add a scenario with :func:`register_scenario`, a method with
:func:`~auralservo.experiments.methods.register_method`.
"""

from __future__ import annotations

import copy
import math
import statistics
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..core.paper import SAMPLE_RATE, WINDOW_LENGTH
from ..sensing.energies import frame_energies
from ..sensing.itd import gcc_phat_itd
from ..simulation.results import RunResult
from .methods import METHODS, MethodFactory, method_controller, run_method
from .schema import Scenario, load_scenario, parse_scenario
from .sweep import (
    EPISODE_COLUMNS,
    Axis,
    Sweep,
    SweepError,
    _batches,
    _dask,
    _episode_scenario,
    _local,
    episode_row,
    wilson_interval,
)

__all__ = [
    "CompareScenario",
    "SCENARIOS",
    "register_scenario",
    "run_method_episode",
    "step_costs",
    "CompareResult",
    "run_compare",
    "read_episodes",
    "failure_table",
    "write_report",
]

#: The evaluation seed: start poses and episode seeds of the comparison. Tuning used
#: other seeds (see the README), so that no method is tuned on the starts it is judged on.
EVAL_SEED = 2026

#: Columns of ``episodes.csv``: the scenario, the method, the sweep's own columns, and the
#: errors while a moving source moves.
COLUMNS = ("scenario", "method", "index", "cell", "rt60") + EPISODE_COLUMNS + (
    "final_distance_err_m", "follow_distance_err_m", "follow_bearing_err_deg",
)  # fmt: skip


@dataclass(frozen=True)
class CompareScenario:
    """A comparison scenario: ``factory(quick, seed) -> Sweep``, a description, and whether
    its source moves (then the table reports the errors while following)."""

    factory: Callable[[bool, int], Sweep]
    description: str
    moving: bool = False


def _base(name: str, **changes: Any) -> dict[str, Any]:
    """A built-in scenario's table on the energy engine, with an omnidirectional source and
    top-level ``changes``.

    Omnidirectional, because every method here ranges by the energy against E* taught in
    front of the source: with the loudspeaker of Fig. 5, a robot approaching from its side
    or back stops short of 0.8 m whatever its method, which says nothing about localizing
    against servoing."""
    data = copy.deepcopy(load_scenario(name).data)
    data["engine"] = "energy"
    data["source"]["directivity"] = {"kind": "omni"}
    data.update(changes)
    return data


def _zone(data: dict[str, Any], **changes: Any) -> dict[str, Any]:
    data["environment"]["zones"][0].update(changes)
    return data


def _parsed(data: dict[str, Any]) -> Scenario:
    return parse_scenario(data)


_GRID_REGION = {"distance": [1.5, 3.5], "bearing_deg": [-180.0, 180.0]}


def _room_grid(quick: bool, seed: int, snr_db: float | None = None,
               region: dict | None = None, starts: int = 63) -> Sweep:  # fmt: skip
    data = _base("paper-positioning", duration=6.0 if quick else 60.0)
    if snr_db is not None:
        data["acoustics"]["snr_db"] = snr_db
    return Sweep(_parsed(data), starts=1 if quick else starts, seed=seed,
                 start=dict(region or _GRID_REGION), name="room")  # fmt: skip


def _behind(quick: bool, seed: int) -> Sweep:
    return _room_grid(quick, seed, region={"distance": [1.5, 3.5], "bearing_deg": [150.0, 210.0]},
                      starts=21)  # fmt: skip


def _low_snr(quick: bool, seed: int) -> Sweep:
    return _room_grid(quick, seed, snr_db=10.0, starts=63)


def _rt60(quick: bool, seed: int) -> Sweep:
    data = _base("paper-positioning", duration=6.0 if quick else 60.0)
    values = (0.2, 1.0) if quick else (0.2, 0.4, 0.6, 0.8, 1.0)
    return Sweep(_parsed(data), (Axis("environment.zones.0.rt60", values),),
                 starts=1 if quick else 21, seed=seed, start=dict(_GRID_REGION),
                 name="rt60")  # fmt: skip


def _moving(quick: bool, seed: int) -> Sweep:
    data = _base("paper-following", duration=6.0 if quick else 60.0)
    return Sweep(_parsed(data), repeats=1 if quick else 10, seed=seed, name="moving")


def _zones(quick: bool, seed: int) -> Sweep:
    data = _base("paper-navigation", duration=6.0 if quick else 480.0)
    return Sweep(_parsed(data), repeats=1 if quick else 4, seed=seed, name="zones")


#: The comparison's scenarios by name.
SCENARIOS: dict[str, CompareScenario] = {
    "room": CompareScenario(_room_grid, "the paper's room (8 x 6 x 3 m, RT60 0.58 s, 20 dB SNR), "
                            "63 starts at 1.5-3.5 m, any bearing (a third facing away)"),
    "moving": CompareScenario(_moving, "a source carried across the room at 0.15 m/s (Fig. 7), "
                              "10 seeds", moving=True),
    "zones": CompareScenario(_zones, "the six zones of Fig. 8, RT60 0.58-0.88 s, SNR 20-13 dB, a "
                             "source walked 44 m at 0.1 m/s, 4 seeds", moving=True),
    "behind": CompareScenario(_behind, "the room, 21 starts with the source behind "
                              "(bearing 150-210 deg)"),
    "low-snr": CompareScenario(_low_snr, "the room grid at 10 dB SNR"),
    "rt60": CompareScenario(_rt60, "the room, RT60 0.2-1.0 s, 21 starts each"),
}  # fmt: skip


def register_scenario(name: str, factory: Callable[[bool, int], Sweep], description: str = "",
                      moving: bool = False) -> None:  # fmt: skip
    """Add (or replace) a scenario: ``factory(quick, seed)`` returns its :class:`Sweep`."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"scenario name must be a non-empty string, got {name!r}")
    if not callable(factory):
        raise TypeError(f"scenario factory must be callable, got {factory!r}")
    SCENARIOS[name] = CompareScenario(factory, description, moving)


# -- one episode ------------------------------------------------------------------------------
def _following_errors(result: RunResult) -> tuple[float, float]:
    """Mean |distance - l*| and mean |bearing| over the steps while the source moves."""
    if len(result) < 2 or result.desired_distance is None:
        return math.nan, math.nan
    moving = np.r_[False, np.hypot(*np.diff(result.source, axis=0).T) > 1e-9]
    if not moving.any():
        return math.nan, math.nan
    d = np.abs(result.distance[moving] - result.desired_distance)
    b = np.abs(result.bearing_deg[moving])
    return float(np.mean(d)), float(np.mean(b))


def run_method_episode(sweep: Sweep, method: str, index: int, keep: bool = False,
                       factory: MethodFactory | None = None) -> dict[str, Any]:  # fmt: skip
    """Episode ``index`` of ``sweep`` driven by ``method`` (built by ``factory``, by default
    the registered one): its row, and its run under ``"_run"`` with ``keep``."""
    scenario = _episode_scenario(sweep, index)
    result = run_method(method, scenario, factory)
    row = episode_row(sweep, index, scenario, result)
    row["method"] = method
    row["rt60"] = scenario["environment"]["zones"][0]["rt60"] if scenario[
        "environment"]["zones"] else 0.0  # fmt: skip
    row["follow_distance_err_m"], row["follow_bearing_err_deg"] = _following_errors(result)
    row["final_distance_err_m"] = abs(result.final_distance - scenario["teach"]["distance"])
    if keep:
        row["_run"] = result
    return row


# -- CPU per step -----------------------------------------------------------------------------
def _uses_itd(controller: Any) -> bool:
    return bool(getattr(controller, "uses_itd", False)) or "itd" in controller.task.names


def step_costs(methods: Sequence[str], scenario: Scenario | None = None, *, blocks: int = 64,
               repeats: int = 5, seed: int = 0) -> dict[str, float]:  # fmt: skip
    """Median CPU seconds of one control step of each method, on the same 2560 x 2 blocks.

    A step is what the robot computes per window: the energies (``frame_energies``), the
    GCC-PHAT ITD for methods that use it, and the controller's step (the features and the
    law, or the localization and the go-to-pose controller). The blocks are white noise,
    3 dB louder and 5 samples later on the left. Each method first runs ``blocks`` steps
    (the baseline past its probing phase), then each of ``repeats`` rounds times ``blocks``
    steps; the median of the rounds is reported.
    """
    scenario = scenario if scenario is not None else _parsed(_base("paper-positioning"))
    rng = np.random.default_rng(seed)
    audio = rng.standard_normal((blocks, WINDOW_LENGTH + 8))
    data = [np.stack([1.4 * a[:-8], a[5:-3]], axis=1) for a in audio]
    spacing = scenario["robot"]["mics"]["spacing"]
    out: dict[str, float] = {}
    for name in methods:
        ctrl = method_controller(name, scenario)
        e = frame_energies(data[0])
        ctrl.teach(left=float(e[0]) * 2.0, right=float(e[1]) * 2.0, rho=1.0)
        itd = _uses_itd(ctrl)

        def one(block: np.ndarray, ctrl: Any = ctrl, itd: bool = itd) -> None:
            left, right = frame_energies(block)
            tau = gcc_phat_itd(block, SAMPLE_RATE, spacing) if itd else None
            ctrl.step(left=float(left), right=float(right), itd=tau)

        for b in data:  # warm up, and past the baseline's probing
            one(b)
        rounds = []
        for _ in range(repeats):
            t0 = time.thread_time()
            for b in data:
                one(b)
            rounds.append((time.thread_time() - t0) / len(data))
        out[name] = statistics.median(rounds)
    return out


# -- the comparison ---------------------------------------------------------------------------
def _sample_runs(scenario: str, methods: Sequence[str], samples: int, quick: bool, seed: int
                 ) -> dict[str, list[RunResult]]:  # fmt: skip
    """``samples`` runs of each method, at episodes spread evenly over the scenario's grid."""
    sweep = SCENARIOS[scenario].factory(quick, seed)
    n = len(sweep)
    picks = sorted({int(k * n / samples) for k in range(min(samples, n))})
    return {m: [run_method_episode(sweep, m, i, keep=True)["_run"] for i in picks]
            for m in methods}  # fmt: skip


@dataclass
class CompareResult:
    """Rows by episode (scenario, method, ...), the per-step costs, and the sample runs kept
    for the trajectory figure."""

    rows: list[dict[str, Any]]
    costs: dict[str, float]
    samples: dict[str, list[RunResult]]
    scenarios: list[str]
    methods: list[str]
    quick: bool
    seconds: float


def run_compare(
    scenarios: Sequence[str] | None = None,
    methods: Sequence[str] | None = None,
    *,
    quick: bool = False,
    seed: int = EVAL_SEED,
    workers: int = 1,
    scheduler: Any = None,
    samples: int = 8,
    on_rows: Callable[[list[dict[str, Any]]], None] | None = None,
) -> CompareResult:
    """Run every method on every scenario (in parallel with ``workers`` or a Dask
    ``scheduler``); keep ``samples`` runs of the first scenario per method for the figure."""
    t0 = time.perf_counter()
    scenarios = list(SCENARIOS) if scenarios is None else list(scenarios)
    methods = list(METHODS) if methods is None else list(methods)
    for s in scenarios:
        if s not in SCENARIOS:
            raise SweepError(
                f"--scenarios: unknown scenario {s!r}; choose from {sorted(SCENARIOS)}"
            )
    for m in methods:
        if m not in METHODS:
            raise SweepError(f"--methods: unknown method {m!r}; choose from {sorted(METHODS)}")
    if workers < 1:
        raise SweepError(f"--workers: must be >= 1, got {workers}")
    rows: list[dict[str, Any]] = []
    for sname in scenarios:
        sweep = SCENARIOS[sname].factory(quick, seed).checked()
        base = sweep.to_dict()
        for method in methods:
            payload = {**base, "method": method, "factory": METHODS[method]}
            batches = _batches(list(range(len(sweep))), workers if scheduler is None else 4,
                               None)  # fmt: skip
            stream = _dask(payload, batches, scheduler) if scheduler is not None else _local(
                payload, batches, workers)  # fmt: skip
            for got in stream:
                for r in got:
                    r["scenario"] = sname
                rows.extend(got)
                if on_rows is not None:
                    on_rows(got)
    rows.sort(key=lambda r: (scenarios.index(r["scenario"]), methods.index(r["method"]),
                             r["index"]))  # fmt: skip
    kept: dict[str, list[RunResult]] = {}
    if samples and scenarios:
        kept = _sample_runs(scenarios[0], methods, 1 if quick else samples, quick, seed)
    costs = step_costs(methods)
    return CompareResult(rows, costs, kept, scenarios, methods, quick, time.perf_counter() - t0)


def report_from(episodes: str | Path, *, quick: bool = False, seed: int = EVAL_SEED,
                samples: int = 8) -> CompareResult:  # fmt: skip
    """A :class:`CompareResult` from a finished comparison's ``episodes.csv``: its rows as
    they were, the sample runs and the per-step costs measured again."""
    t0 = time.perf_counter()
    rows = read_episodes(episodes)
    scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
    methods = list(dict.fromkeys(r["method"] for r in rows))
    kept: dict[str, list[RunResult]] = {}
    if samples and scenarios:
        kept = _sample_runs(scenarios[0], methods, 1 if quick else samples, quick, seed)
    return CompareResult(rows, step_costs(methods), kept, scenarios, methods, quick,
                         time.perf_counter() - t0)


# -- the report -------------------------------------------------------------------------------
def _mean(values: Sequence[float]) -> float:
    v = [float(x) for x in values if x is not None and math.isfinite(float(x))]
    return float(np.mean(v)) if v else math.nan


def _f(value: float, fmt: str) -> str:
    return "-" if not math.isfinite(value) else format(value, fmt)


def method_summary(rows: Sequence[dict[str, Any]], costs: dict[str, float] | None = None
                   ) -> dict[str, Any]:  # fmt: skip
    """The measures of one method on one scenario (or one grid cell)."""
    n = len(rows)
    ok = sum(bool(r["converged"]) for r in rows)
    lo, hi = wilson_interval(ok, n)
    away = [r for r in rows if abs(float(r["start_bearing_deg"])) > 90.0]
    return {
        "episodes": n,
        "converged": ok,
        "success_rate": ok / n if n else math.nan,
        "success_lo95": lo,
        "success_hi95": hi,
        "collision": sum(r["outcome"] == "collision" for r in rows),
        "timeout": sum(r["outcome"] == "timeout" for r in rows),
        "facing_away": len(away),
        "facing_away_converged": sum(bool(r["converged"]) for r in away),
        "final_distance_err_m": _mean([r["final_distance_err_m"] for r in rows]),
        "abs_final_bearing_deg": _mean([r["abs_final_bearing_deg"] for r in rows]),
        "time_to_converge_s": _mean([r["outcome_time_s"] for r in rows if r["converged"]]),
        "path_length_m": _mean([r["path_length_m"] for r in rows]),
        "follow_distance_err_m": _mean([r["follow_distance_err_m"] for r in rows]),
        "follow_bearing_err_deg": _mean([r["follow_bearing_err_deg"] for r in rows]),
    }


def summary_table(result: CompareResult, scenario: str, cell: int | None = None
                  ) -> list[dict[str, Any]]:  # fmt: skip
    """One summary row per method for ``scenario`` (one grid cell of it, or all)."""
    out = []
    for m in result.methods:
        rs = [r for r in result.rows if r["scenario"] == scenario and r["method"] == m
              and (cell is None or r["cell"] == cell)]  # fmt: skip
        out.append({"method": m, **method_summary(rs), "cpu_us_per_step":
                    1e6 * result.costs.get(m, math.nan)})  # fmt: skip
    return out


def markdown_table(summary: Sequence[dict[str, Any]], moving: bool = False) -> str:
    head = ["method", "success (95 % CI)", "collision / timeout", "facing away: converged",
            "final distance err (m)", "final abs bearing (deg)", "time to converge (s)",
            "path (m)"]  # fmt: skip
    if moving:
        head += ["distance err following (m)", "bearing err following (deg)"]
    head.append("CPU / step (us)")
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for s in summary:
        cells = [
            s["method"],
            f"{s['converged']}/{s['episodes']} = {_f(100 * s['success_rate'], '.0f')} % "
            f"[{_f(100 * s['success_lo95'], '.0f')}, {_f(100 * s['success_hi95'], '.0f')}]",
            f"{s['collision']} / {s['timeout']}",
            f"{s['facing_away_converged']}/{s['facing_away']}",
            _f(s["final_distance_err_m"], ".2f"),
            _f(s["abs_final_bearing_deg"], ".1f"),
            _f(s["time_to_converge_s"], ".1f"),
            _f(s["path_length_m"], ".1f"),
        ]
        if moving:
            cells += [_f(s["follow_distance_err_m"], ".2f"), _f(s["follow_bearing_err_deg"], ".1f")]
        cells.append(_f(s["cpu_us_per_step"], ".0f"))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def failure_table(rows: Sequence[dict[str, Any]], methods: Sequence[str]) -> str:
    """The failures of each method, by how they ended and how they started: facing away
    (|start bearing| > 90 deg) or not, far (start > 2.5 m) or not."""
    head = ["method", "failed", "collision", "timeout", "started facing away",
            "started ahead, far (> 2.5 m)", "started ahead, near"]  # fmt: skip
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for m in methods:
        bad = [r for r in rows if r["method"] == m and not r["converged"]]
        away = [r for r in bad if abs(float(r["start_bearing_deg"])) > 90.0]
        ahead = [r for r in bad if r not in away]
        far = [r for r in ahead if float(r["start_distance_m"]) > 2.5]
        n = sum(r["method"] == m for r in rows)
        lines.append(
            f"| {m} | {len(bad)}/{n} | {sum(r['outcome'] == 'collision' for r in bad)} | "
            f"{sum(r['outcome'] == 'timeout' for r in bad)} | {len(away)} | {len(far)} | "
            f"{len(ahead) - len(far)} |"
        )
    return "\n".join(lines)


def read_episodes(path: str | Path) -> list[dict[str, Any]]:
    """The rows of a comparison's ``episodes.csv``, typed as :func:`run_compare` gives them."""
    import csv

    def typed(key: str, text: str) -> Any:
        if key in ("converged", "features_converged"):
            return text == "True"
        if key in ("index", "cell", "start", "repeat", "steps"):
            return int(text)
        if key in ("scenario", "method", "outcome", "failed"):
            return text
        try:
            return float(text)
        except ValueError:
            return text

    with Path(path).open(newline="") as fh:
        return [{k: typed(k, v) for k, v in r.items()} for r in csv.DictReader(fh)]


def write_report(result: CompareResult, out: str | Path, figures: bool = True) -> Path:
    """``report.md`` (a table per scenario), ``episodes.csv`` and the figures, in ``out``."""
    import csv

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    with (out / "episodes.csv").open("w", newline="") as fh:
        writer = csv.DictWriter(fh, COLUMNS, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(result.rows)
    lines = [
        "# Comparison: aural servo against localize-then-move",
        "",
        f"{len(result.rows)} episodes{' (quick form)' if result.quick else ''}, evaluation seed "
        f"{EVAL_SEED}, energy engine; success = final distance within 10 % of the desired "
        "0.8 m and |bearing| <= 5 deg. CPU / step: median per control step on the same "
        "2560 x 2 blocks (energies, GCC-PHAT where used, and the controller).",
        "",
    ]
    for sname in result.scenarios:
        entry = SCENARIOS[sname]
        lines += [f"## {sname}", "", entry.description, "",
                  markdown_table(summary_table(result, sname), entry.moving), "",
                  "Failures:", "",
                  failure_table([r for r in result.rows if r["scenario"] == sname],
                                result.methods), ""]  # fmt: skip
        sweep = entry.factory(result.quick, EVAL_SEED)
        if sweep.axes:
            for cell, values in enumerate(sweep.cells):
                what = ", ".join(f"{a.key} = {v}" for a, v in zip(sweep.axes, values))
                lines += [f"### {sname}: {what}", "",
                          markdown_table(summary_table(result, sname, cell), entry.moving), ""]
    if figures:
        from .figures import compare_figures

        paths = compare_figures(result, out)
        lines += ["## Figures", ""] + [f"![{p.stem}]({p.name})" for p in paths] + [""]
    report = out / "report.md"
    report.write_text("\n".join(lines))
    return report
