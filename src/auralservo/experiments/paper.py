"""The paper's experiments, reproduced in simulation: fig3, fig5, fig7, fig8, fig9,
frontback and kernels.

Each is defined by a sweep file shipped with the package (``experiments/sweeps/*.toml``)
or by a built-in scenario, and :func:`run_experiment` writes PNG figures, CSV tables and
``report.md``: the measured figures, the command that produced them, and a table "the paper
reports / this simulation shows". Nothing is printed; the library writes only into ``out``.
"""

from __future__ import annotations

import copy
import csv
import math
import time
import tomllib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from ..simulation.results import BEARING_TOL_DEG, DISTANCE_TOL, RunResult
from .schema import Scenario, load_scenario
from .sweep import (
    Sweep,
    episode_row,
    run_episode_result,
    run_sweep,
    scenario_from_table,
)

__all__ = ["EXPERIMENTS", "Report", "run_experiment", "load_experiment_sweep"]


@dataclass
class Report:
    """What an experiment measured: ``figures`` (name -> value) for the tests and the
    README, the paper-versus-simulation ``comparison`` rows, and where it was written."""

    name: str
    command: str
    episodes: int
    seconds: float
    figures: dict[str, Any] = field(default_factory=dict)
    comparison: list[tuple[str, str, str]] = field(default_factory=list)
    tables: dict[str, list[dict[str, Any]]] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    out: Path | None = None
    headline: str = ""

    def markdown(self) -> str:
        lines = [f"# {self.name}", "", "Produced by:", "", "```sh", self.command, "```", "",
                 f"{self.episodes} episodes in {self.seconds:.1f} s. Success: within "
                 f"{100 * DISTANCE_TOL:g} % of the desired distance and {BEARING_TOL_DEG:g} "
                 "degrees of bearing.", ""]  # fmt: skip
        if self.headline:
            lines += [self.headline, ""]
        lines += ["| | the paper reports | this simulation shows |", "|---|---|---|"]
        lines += [f"| {_esc(a)} | {_esc(b)} | {_esc(c)} |" for a, b, c in self.comparison]
        lines.append("")
        for note in self.notes:
            lines += [note, ""]
        for title, rows in self.tables.items():
            if not rows:
                continue
            cols = list(rows[0])
            lines += [f"## {title}", "", "| " + " | ".join(cols) + " |",
                      "|" + "---|" * len(cols)]  # fmt: skip
            lines += ["| " + " | ".join(_fmt(r[c]) for c in cols) + " |" for r in rows]
            lines.append("")
        figs = sorted(p.name for p in self.out.glob("*.png")) if self.out else []
        if figs:
            lines += ["## Figures", ""] + [f"![{f}]({f})" for f in figs] + [""]
        return "\n".join(lines)


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return "-" if not math.isfinite(v) else f"{v:.3g}"
    return str(v)


def _write_csv(path: Path, rows: Sequence[dict[str, Any]]) -> None:
    if not rows:
        return
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


# -- definitions ------------------------------------------------------------------------------
def _definition(name: str) -> dict[str, Any]:
    entry = resources.files("auralservo.experiments") / "sweeps" / f"{name}.toml"
    return tomllib.loads(entry.read_text())


def load_experiment_sweep(name: str, quick: bool = False, engine: str = "energy") -> Sweep:
    """The sweep of experiment ``name`` (its shipped file), in its quick form if asked."""
    table = copy.deepcopy(_definition(name))
    quick_table = table.pop("quick", {})
    if quick:
        table["sweep"].update(quick_table)
    scenario = dict(table["scenario"])
    scenario["engine"] = engine
    table["scenario"] = scenario
    return Sweep.from_dict(table, f"builtin:{name}")


def _command(name: str, engine: str, quick: bool, out: Path) -> str:
    return (f"auralservo experiment {name} --engine {engine}"
            f"{' --quick' if quick else ''} --out {out}")  # fmt: skip


def _rooms(scenario: Scenario):
    from .build import build_environment

    env = build_environment(scenario)
    return env.zones if env is not None else ()


def _run_all(sweep: Sweep, workers: int) -> list[tuple[Scenario, RunResult]]:
    """Every episode of a small sweep, with its full RunResult (for trajectories)."""
    indices = list(range(len(sweep)))
    if workers <= 1 or len(indices) == 1:
        return [run_episode_result(sweep, i) for i in indices]
    from joblib import Parallel, delayed, parallel_config

    with parallel_config(backend="loky", inner_max_num_threads=1):
        return Parallel(n_jobs=min(workers, len(indices)))(
            delayed(run_episode_result)(sweep, i) for i in indices
        )


def _rows(sweep: Sweep, pairs: Sequence[tuple[Scenario, RunResult]]) -> list[dict[str, Any]]:
    return [episode_row(sweep, i, sc, r) for i, (sc, r) in enumerate(pairs)]


def _str_rows(rows: Sequence[dict[str, Any]]) -> list[dict[str, str]]:
    from .sweep import _cell

    return [{k: _cell(v) for k, v in r.items()} for r in rows]


# -- fig3 ------------------------------------------------------------------------------------
WALL_BINS = (0.0, 0.5, 1.0, 1.5, 2.0, 3.0)


def fig3(out: Path, engine: str, quick: bool, workers: int) -> Report:
    from .figures import curves, heatmap, save_figure

    sweep = load_experiment_sweep("fig3", quick, engine)
    t0 = time.perf_counter()
    result = run_sweep(sweep, out / "sweep", workers=workers, progress=None)
    seconds = time.perf_counter() - t0
    rt_key, d_key = sweep.keys
    summary = result.summary
    table = [{"rt60_s": r[rt_key], "distance_m": r[d_key],
              "mean_abs_error_deg": r["abs_final_bearing_deg_mean"],
              "std_abs_error_deg": r["abs_final_bearing_deg_std"],
              "success_rate": r["success_rate"]} for r in summary]  # fmt: skip
    _write_csv(out / "fig3_error_by_rt60_distance.csv", table)
    ax = heatmap(summary, rt_key, d_key, "abs_final_bearing_deg_mean",
                 label="mean |final orientation error| [deg]",
                 title="Fig. 3: ILD-only orientation, 8 x 6 m room")  # fmt: skip
    ax.set_xlabel("distance to the source [m]")
    ax.set_ylabel("RT60 [s]")
    save_figure(ax, out / "fig3_heatmap.png", dpi=80)
    # against the distance to the nearest wall
    wall_rows = []
    for rt in sorted({r[rt_key] for r in summary}):
        for lo, hi in zip(WALL_BINS[:-1], WALL_BINS[1:]):
            errs = [float(r["abs_final_bearing_deg"]) for r in result.rows
                    if float(r[rt_key]) == rt and lo <= float(r["final_wall_m"]) < hi]  # fmt: skip
            if errs:
                wall_rows.append({
                    "rt60_s": rt, "wall_m": f"{lo:g}-{hi:g}", "wall_mid": (lo + hi) / 2,
                    "episodes": len(errs), "mean_abs_error_deg": float(np.mean(errs)),
                    "std_abs_error_deg": float(np.std(errs)),
                })  # fmt: skip
    _write_csv(out / "fig3_error_by_wall_distance.csv", wall_rows)
    ax = curves(wall_rows, "wall_mid", "mean_abs_error_deg", group_key="rt60_s",
                ylabel="mean |final orientation error| [deg]")  # fmt: skip
    ax.set_xlabel("distance from the microphones to the nearest wall [m]")
    save_figure(ax, out / "fig3_wall.png")

    def mean_where(key: str, value: Any) -> float:
        return float(np.mean([r["abs_final_bearing_deg_mean"] for r in summary if r[key] == value]))

    rts = sorted({r[rt_key] for r in summary})
    ds = sorted({r[d_key] for r in summary})
    by_rt = {rt: mean_where(rt_key, rt) for rt in rts}
    by_d = {d: mean_where(d_key, d) for d in ds}
    near = [r["mean_abs_error_deg"] for r in wall_rows if r["wall_mid"] < 0.5 and r["rt60_s"] > 0]
    far = [r["mean_abs_error_deg"] for r in wall_rows if r["wall_mid"] > 1.0 and r["rt60_s"] > 0]
    figures = {
        "episodes": len(result.rows),
        "seconds": seconds,
        "episodes_per_s": len(result.rows) / seconds,
        "error_by_rt60": by_rt,
        "error_by_distance": by_d,
        "error_near_wall": float(np.mean(near)) if near else math.nan,
        "error_away_from_wall": float(np.mean(far)) if far else math.nan,
        "success_rate": float(np.mean([r["converged"] == "true" for r in result.rows])),
    }
    grows_rt = by_rt[rts[-1]] > by_rt[rts[0]]
    grows_d = by_d[ds[-1]] > by_d[ds[0]]
    report = Report("fig3", "", len(result.rows), seconds, figures, tables={
        "Mean |final orientation error| (deg) by RT60 and distance": table,
        "By distance to the nearest wall": [{k: v for k, v in r.items() if k != "wall_mid"}
                                            for r in wall_rows],
    })  # fmt: skip
    rt_text = ", ".join(f"{rt:g} s: {v:.1f}" for rt, v in by_rt.items())
    d_text = ", ".join(f"{d:g} m: {v:.1f}" for d, v in by_d.items())
    report.comparison = [
        ("error against RT60", "grows with RT60",
         f"{'grows' if grows_rt else 'does NOT grow'}: mean abs. error (deg) by RT60 {rt_text}"),
        ("error against distance", "grows with distance",
         f"{'grows' if grows_d else 'does NOT grow'}: by distance {d_text}"),
        ("near walls", "bias worst near walls",
         f"{figures['error_near_wall']:.1f} deg within 0.5 m of a wall vs "
         f"{figures['error_away_from_wall']:.1f} deg beyond 1 m (reverberant rooms)"),
    ]  # fmt: skip
    report.headline = (f"fig3: {len(result.rows)} episodes in {seconds:.1f} s "
                       f"({figures['episodes_per_s']:.0f} episodes/s); mean |final error| "
                       f"{by_rt[rts[0]]:.1f} deg at RT60 {rts[0]:g} s to {by_rt[rts[-1]]:.1f} deg "
                       f"at {rts[-1]:g} s, {by_d[ds[0]]:.1f} deg at {ds[0]:g} m to "
                       f"{by_d[ds[-1]]:.1f} deg at {ds[-1]:g} m")  # fmt: skip
    return report


# -- fig5 ------------------------------------------------------------------------------------
def fig5(out: Path, engine: str, quick: bool, workers: int) -> Report:
    from .figures import save_figure, time_series, trajectories

    sweep = load_experiment_sweep("fig5", quick, engine)
    t0 = time.perf_counter()
    pairs = _run_all(sweep, workers)
    seconds = time.perf_counter() - t0
    rows = _rows(sweep, pairs)
    _write_csv(out / "fig5_episodes.csv", _str_rows(rows))
    runs = [r for _, r in pairs]
    labels = [f"start {i}: {r['outcome']}" for i, r in enumerate(rows)]
    save_figure(trajectories(runs, _rooms(pairs[0][0]), labels, "Fig. 5: positioning"),
                out / "fig5_trajectories.png")  # fmt: skip
    save_figure(time_series(runs, labels, 0.8, "Fig. 5: distance, bearing, feature errors"),
                out / "fig5_errors.png")  # fmt: skip
    n = len(rows)
    conv = sum(r["converged"] for r in rows)
    feat = sum(r["features_converged"] for r in rows)
    failed = {f: sum(r["failed"] == f for r in rows) for f in ("distance", "bearing",
                                                                "distance+bearing")}  # fmt: skip
    figures = {"episodes": n, "converged": conv, "features_converged": feat,
               "collisions": sum(r["outcome"] == "collision" for r in rows),
               "final_distance_m": [r["final_distance_m"] for r in rows],
               "final_bearing_deg": [r["final_bearing_deg"] for r in rows], "failed": failed}
    table = [{"start": str(sc["robot"]["start"]), "outcome": r["outcome"],
              "failed": r["failed"] or "-", "final_distance_m": r["final_distance_m"],
              "final_bearing_deg": r["final_bearing_deg"],
              "features_converged": r["features_converged"]}
             for (sc, _), r in zip(pairs, rows)]  # fmt: skip
    report = Report("fig5", "", n, seconds, figures, tables={"Episodes": table})
    report.comparison = [
        ("from various starts", "converges to a pose satisfying the desired features",
         f"features converge (rho, E within 5 %) from {feat} of {n} starts"),
        ("pose reached", "not a circle: shaped by the loudspeaker's radiation",
         f"{conv} of {n} end within 10 % and 5 deg of facing the source at 0.8 m; failed "
         f"conditions: {', '.join(f'{k} {v}' for k, v in failed.items() if v) or 'none'}"),
    ]  # fmt: skip
    report.headline = (f"fig5: {conv}/{n} starts converged (pose), {feat}/{n} features "
                       f"converged; final distances "
                       f"{', '.join(f'{d:.2f}' for d in figures['final_distance_m'])} m")
    return report


# -- single runs: fig7, fig8, fig9 -------------------------------------------------------------
def _one(scenario: Scenario) -> tuple[Sweep, Scenario, RunResult]:
    sweep = Sweep(scenario, seed=scenario["seed"])
    sc, result = run_episode_result(sweep, 0)
    return sweep, sc, result


def _follow_run(
    out: Path, name: str, scenario: Scenario, title: str
) -> tuple[Scenario, RunResult, float, dict[str, Any]]:
    """Run one following episode (timed), write its figures and CSV; its figures as data."""
    t0 = time.perf_counter()
    _, sc, result = _one(scenario)
    seconds = time.perf_counter() - t0
    _follow_figures(out, name, sc, result, title)
    result.to_csv(out / f"{name}_run.csv")
    return sc, result, seconds, _follow_figures_dict(result)


def _follow_figures(out: Path, name: str, sc: Scenario, result: RunResult, title: str) -> None:
    from .figures import save_figure, time_series, trajectories

    save_figure(trajectories([result], _rooms(sc), title=title), out / f"{name}_trajectory.png")
    save_figure(time_series([result], desired_distance=sc["teach"]["distance"], title=title),
                out / f"{name}_time.png")  # fmt: skip


def _follow_figures_dict(result: RunResult) -> dict[str, Any]:
    half = result.t >= 0.5 * result.t[-1]
    return {
        "steps": len(result),
        "outcome": result.outcome.kind,
        "final_distance_m": result.final_distance,
        "mean_distance_m": float(np.mean(result.distance)),
        "mean_distance_second_half_m": float(np.mean(result.distance[half])),
        "max_distance_m": float(result.distance.max()),
        "mean_abs_bearing_second_half_deg": float(np.mean(np.abs(result.bearing_deg[half]))),
        "collision": result.end_reason == "collision",
    }


def fig7(out: Path, engine: str, quick: bool, workers: int) -> Report:
    sc = load_scenario("paper-following").with_overrides(engine=engine)
    sc, result, seconds, f = _follow_run(out, "fig7", sc, "Fig. 7: following a moving source")
    e_rho = result.error("rho")
    far = result.distance > 1.2
    f["ild_error_spread_far"] = float(np.std(e_rho[far])) if far.any() else math.nan
    f["ild_error_spread_close"] = float(np.std(e_rho[~far & (result.t > 0.5 * result.t[-1])]))
    report = Report("fig7", "", 1, seconds, f)
    report.comparison = [
        ("following", "follows the source accurately with the same law",
         f"{f['outcome']}; second half: mean distance {f['mean_distance_second_half_m']:.2f} m "
         f"(desired 0.8), mean |bearing| {f['mean_abs_bearing_second_half_deg']:.1f} deg; max "
         f"distance {f['max_distance_m']:.2f} m"),
        ("ILD error", "jumps when far, settles when close",
         f"std of e_rho {f['ild_error_spread_far']:.3f} beyond 1.2 m vs "
         f"{f['ild_error_spread_close']:.3f} close (second half)"),
    ]  # fmt: skip
    report.headline = (f"fig7: mean distance {f['mean_distance_second_half_m']:.2f} m, "
                       f"|bearing| {f['mean_abs_bearing_second_half_deg']:.1f} deg (second half)")
    return report


#: The source counts as lost when the robot is this far from it, or hits a wall.
LOST_DISTANCE = 4.0


def fig8(out: Path, engine: str, quick: bool, workers: int) -> Report:
    from .figures import save_figure, trajectories

    sc = load_scenario("paper-navigation").with_overrides(engine=engine)
    if engine == "signal" and quick:
        sc = sc.with_overrides(duration=120.0)
    sc, result, seconds, f = _follow_run(out, "fig8", sc, "Fig. 8: navigation")
    rooms = _rooms(sc)
    ax = trajectories([result], rooms, title="Fig. 8: odometry through six zones")
    save_figure(ax, out / "fig8_odometry.png")
    lost = np.flatnonzero(result.distance > LOST_DISTANCE)
    where = ""
    if result.end_reason == "collision":
        where = f"hit a wall at t = {result.end_time:.1f} s"
    elif len(lost):
        k = int(lost[0])
        zone = _zone_of(rooms, result.mic_midpoint[k])
        where = f"lost at t = {result.t[k]:.1f} s in {zone}"
    f["lost"] = bool(where)
    f["where_lost"] = where
    zone_rows = []
    for z in rooms:
        inside = np.array([_zone_of([z], p) != "-" for p in result.mic_midpoint])
        if inside.any():
            zone_rows.append({"zone": z.name, "rt60_s": z.rt60 if hasattr(z, "rt60") else "-",
                              "time_s": float(inside.sum() * sc["dt"]),
                              "mean_distance_m": float(result.distance[inside].mean()),
                              "max_distance_m": float(result.distance[inside].max())})  # fmt: skip
    _write_csv(out / "fig8_zones.csv", zone_rows)
    report = Report("fig8", "", 1, seconds, f, tables={"By zone": zone_rows})
    report.comparison = [
        ("source lost?", "never lost the source",
         "never lost (distance stayed below "
         f"{LOST_DISTANCE:g} m, no wall hit)" if not where else f"LOST: {where}"),
        ("distance", "(odometry only)",
         f"mean {f['mean_distance_m']:.2f} m, max {f['max_distance_m']:.2f} m, final "
         f"{f['final_distance_m']:.2f} m"),
    ]  # fmt: skip
    report.headline = (f"fig8: {'lost: ' + where if where else 'never lost the source'}; "
                       f"max distance {f['max_distance_m']:.2f} m, "
                       f"final {f['final_distance_m']:.2f} m")
    return report


def _zone_of(rooms: Sequence[Any], xy: np.ndarray) -> str:
    for z in rooms:
        x0, y0 = z.origin[:2]
        if x0 <= xy[0] <= x0 + z.size[0] and y0 <= xy[1] <= y0 + z.size[1]:
            return z.name or "a zone"
    return "-"


def fig9(out: Path, engine: str, quick: bool, workers: int) -> Report:
    # The energy engine models stationary sources only: rotor noise needs the signal engine.
    sc = load_scenario("paper-quadrotor").with_overrides(engine="signal")
    if quick:
        sc = sc.with_overrides(duration=25.0)
    sc, result, seconds, f = _follow_run(out, "fig9", sc, "Fig. 9: led by a quadrotor")
    report = Report("fig9", "", 1, seconds, f)
    report.notes.append("The signal engine is used whatever `--engine` says: the energy engine "
                        "models stationary sources, and rotor noise is not stationary.")
    report.comparison = [
        ("led by a quadrotor", "the ground robot follows the aerial robot",
         f"{f['outcome']}; second half: mean distance {f['mean_distance_second_half_m']:.2f} m, "
         f"mean |bearing| {f['mean_abs_bearing_second_half_deg']:.1f} deg; max distance "
         f"{f['max_distance_m']:.2f} m"),
    ]  # fmt: skip
    report.headline = (f"fig9: mean distance {f['mean_distance_second_half_m']:.2f} m, "
                       f"|bearing| {f['mean_abs_bearing_second_half_deg']:.1f} deg (second half)")
    return report


# -- frontback ---------------------------------------------------------------------------------
def frontback(out: Path, engine: str, quick: bool, workers: int) -> Report:
    from .figures import curves, save_figure

    room = load_experiment_sweep("frontback", quick, engine)
    data = copy.deepcopy(room.scenario.data)
    data["engine"], data["environment"]["zones"], data["duration"] = "freefield", [], 90.0
    free_sc = scenario_from_table(data)
    free = Sweep(free_sc, room.axes, room.starts, room.repeats, room.seed, room.start,
                 name="frontback-freefield")  # fmt: skip
    t0 = time.perf_counter()
    res = {"free field": run_sweep(free, out / "freefield", workers=workers),
           "8 x 6 m room": run_sweep(room, out / "room", workers=workers)}
    seconds = time.perf_counter() - t0
    table, figures = [], {}
    for where, r in res.items():
        rows = r.rows
        n = len(rows)
        paths = [float(x["path_before_front_m"]) for x in rows]
        turned = [float(x["path_before_front_m"]) < float(x["path_length_m"]) or
                  abs(float(x["final_bearing_deg"])) < 90 for x in rows]  # fmt: skip
        figures[where] = {
            "episodes": n,
            "converged": sum(x["converged"] == "true" for x in rows) / n,
            "collision": sum(x["outcome"] == "collision" for x in rows) / n,
            "turned": sum(turned) / n,
            "path_before_turn_median_m": float(np.median(paths)),
            "path_before_turn_max_m": float(np.max(paths)),
        }
        for s in r.summary:
            table.append({"where": where, "bearing_deg": s["start.bearing_deg"],
                          "episodes": s["episodes"], "success_rate": s["success_rate"],
                          "collision": s["collision"],
                          "path_before_turn_m": s["path_before_front_m_mean"],
                          "max_distance_m": s["max_distance_m_mean"]})  # fmt: skip
    _write_csv(out / "frontback.csv", table)
    ax = curves(table, "bearing_deg", "path_before_turn_m", group_key="where",
                ylabel="path driven before the source is ahead [m]")  # fmt: skip
    save_figure(ax, out / "frontback.png")
    ff, rm = figures["free field"], figures["8 x 6 m room"]
    report = Report("frontback", "", sum(v["episodes"] for v in figures.values()), seconds,
                    figures, tables={"By initial bearing": table})  # fmt: skip
    report.comparison = [
        ("source behind, free field", "recovered: the error grows until y_s > 0",
         f"turned in {100 * ff['turned']:.0f} %, converged {100 * ff['converged']:.0f} %; "
         f"median path before turning {ff['path_before_turn_median_m']:.1f} m "
         f"(max {ff['path_before_turn_max_m']:.1f} m)"),
        ("source behind, 8 x 6 m room", "(not reported)",
         f"hits a wall in {100 * rm['collision']:.0f} %, converged "
         f"{100 * rm['converged']:.0f} %; median path before turning "
         f"{rm['path_before_turn_median_m']:.1f} m"),
    ]  # fmt: skip
    report.headline = (f"frontback: free field converged {100 * ff['converged']:.0f} %, room "
                       f"converged {100 * rm['converged']:.0f} % with {100 * rm['collision']:.0f} "
                       "% wall hits")
    return report


# -- kernels -----------------------------------------------------------------------------------
def kernels(out: Path, engine: str, quick: bool, workers: int) -> Report:
    """Figs. 2 and 4: the poses at which the features keep their desired values, computed
    from the free-field model (eqs. 7-8), and the kernels S* of eqs. (23) and (39) checked
    against them: L S* = 0, and a step along S* keeps the features."""
    from ..core.analysis import combined_kernel, exact_interaction_matrix, ild_kernel
    from ..core.interaction import ild_from_geometry
    from ..core.paper import SPACING
    from .figures import _pyplot, save_figure

    t0 = time.perf_counter()
    d = SPACING
    n = 61 if quick else 161
    # the microphone frame's position and heading around a source at the origin
    xs = np.linspace(-2.5, 2.5, n)
    heads = np.radians(np.arange(-180, 180, 10 if quick else 5))
    X, Y, H = np.meshgrid(xs, xs, heads, indexing="ij")
    # source in F_m: y_M forward (heading H), x_M to the right
    dx, dy = -X, -Y
    y_s = dx * np.cos(H) + dy * np.sin(H)
    x_s = dx * np.sin(H) - dy * np.cos(H)
    rho = ild_from_geometry(x_s, y_s, d)
    energy = 0.5 * (1 / ((x_s - d / 2) ** 2 + y_s**2) + 1 / ((x_s + d / 2) ** 2 + y_s**2))
    # desired: rho* of the source 0.3 m right, 0.8 m ahead (Fig. 2); rho* = 1, E* at 0.8 m
    rho2 = ild_from_geometry(0.3, 0.8, d)
    tol = 0.05 if quick else 0.02  # on ln rho and ln E: the grid is coarse
    ild_set = np.abs(np.log(rho / rho2)) < tol
    e_star = 0.5 * 2 / (d * d / 4 + 0.64)
    both = (np.abs(np.log(rho)) < tol) & (np.abs(np.log(energy / e_star)) < tol)
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.8))
    for ax, sel, title in ((axes[0], ild_set, f"Fig. 2: rho = rho({0.3}, {0.8})"),
                           (axes[1], both, "Fig. 4: rho = 1 and E = E*(0.8 m)")):  # fmt: skip
        px, py, ph = X[sel], Y[sel], H[sel]
        ax.quiver(px, py, np.cos(ph), np.sin(ph), angles="xy", scale=30, width=0.003,
                  color="tab:blue")  # fmt: skip
        ax.plot(0, 0, "*", color="tab:purple", ms=12)
        ax.set_aspect("equal")
        ax.set_xlim(-2.6, 2.6)
        ax.set_ylim(-2.6, 2.6)
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.grid(True, alpha=0.3)
    save_figure(fig, out / "kernels.png")
    # Fig. 4's set: one circle of radius 0.8 m around the source, facing it
    radius = np.hypot(X[both], Y[both])
    facing = np.degrees(np.arctan2(-x_s[both], y_s[both]))
    # kernels at sample poses: L S* = 0 (eqs. 23, 39)
    residual_ild = max(float(np.abs(exact_interaction_matrix(("ild",), xx, yy, d)
                                     @ ild_kernel(xx, yy, d)).max())
                       for xx, yy in ((0.3, 0.8), (-0.5, 1.2), (1.0, 0.4)))  # fmt: skip
    residual_both = max(float(np.abs(exact_interaction_matrix(("ild", "energy"), xx, yy, d)
                                      @ combined_kernel(xx, yy)).max())
                        for xx, yy in ((0.0, 0.8), (0.2, 1.5)))  # fmt: skip
    # the desired pose (source 0.8 m straight ahead) is in Fig. 4's set and in S*'s motion
    desired_in_set = bool(np.any((np.abs(radius - 0.8) < 0.05) & (np.abs(facing) < 5)))
    figures = {
        "ild_set_poses": int(ild_set.sum()),
        "both_set_poses": int(both.sum()),
        "both_radius_min_m": float(radius.min()),
        "both_radius_max_m": float(radius.max()),
        "both_ahead_poses": int((np.abs(facing) < 90).sum()),
        "both_behind_poses": int((np.abs(facing) >= 90).sum()),
        "both_facing_max_abs_deg": float(np.abs(facing[np.abs(facing) < 90]).max()),
        "both_behind_off_max_deg": float((180 - np.abs(facing[np.abs(facing) >= 90])).max())
        if (np.abs(facing) >= 90).any() else math.nan,
        "residual_ild": residual_ild,
        "residual_combined": residual_both,
        "desired_in_set": desired_in_set,
    }
    seconds = time.perf_counter() - t0
    report = Report("kernels", "", 0, seconds, figures)
    report.comparison = [
        ("Fig. 2: fixed rho", "concentric circles around the source",
         f"{figures['ild_set_poses']} grid poses keep rho (ln rho within {tol:g}); "
         f"max |L_rho S*| = {residual_ild:.1e}"),
        ("Fig. 4: rho and E", "one circle around the source, fixed orientation",
         f"radius {figures['both_radius_min_m']:.3f}-{figures['both_radius_max_m']:.3f} m, "
         f"{figures['both_ahead_poses']} poses with the source within "
         f"{figures['both_facing_max_abs_deg']:.1f} deg of straight ahead, and as many "
         f"({figures['both_behind_poses']}) with it within "
         f"{figures['both_behind_off_max_deg']:.1f} deg of straight BEHIND: rho and E cannot "
         f"tell front from back; max |L S*| = {residual_both:.1e}; the desired pose is in the "
         f"set: {desired_in_set}"),
    ]  # fmt: skip
    report.notes.append(
        "The paper draws Fig. 4 for sources in front (y_s > 0). Over all headings the set "
        "{rho = 1, E = E*} is two circles of poses on the same circle of positions: facing the "
        "source and facing away from it, the front/back ambiguity (see `frontback`)."
    )
    report.headline = (f"kernels: Fig. 4's set is a circle of radius "
                       f"{figures['both_radius_min_m']:.2f}-{figures['both_radius_max_m']:.2f} m"
                       f" facing the source within {figures['both_facing_max_abs_deg']:.1f} deg"
                       " (or facing away)")
    return report


def beyond(out: Path, engine: str, quick: bool, workers: int) -> Report:
    """Beyond the paper: each option of the servo with and without it (experiments.beyond)."""
    from .beyond import beyond as run

    return run(out, engine, quick, workers)


EXPERIMENTS: dict[str, Callable[[Path, str, bool, int], Report]] = {
    "fig3": fig3,
    "fig5": fig5,
    "fig7": fig7,
    "fig8": fig8,
    "fig9": fig9,
    "frontback": frontback,
    "kernels": kernels,
    "beyond": beyond,
}


def run_experiment(name: str, out: str | Path, engine: str = "energy", quick: bool = False,
                   workers: int = 2) -> Report:  # fmt: skip
    """Run experiment ``name`` and write its figures, tables and ``report.md`` into ``out``."""
    from .sweep import SweepError

    if name not in EXPERIMENTS:
        raise SweepError(f"experiment: unknown name {name!r}; choose from {sorted(EXPERIMENTS)}")
    if engine not in ("energy", "signal"):
        raise SweepError(f"--engine: {engine!r} is not one of energy, signal")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    for sub in ("sweep", "freefield", "room"):  # an experiment starts afresh
        for stale in ("episodes.csv", "summary.csv", "sweep.toml"):
            (out / sub / stale).unlink(missing_ok=True)
    t0 = time.perf_counter()
    report = EXPERIMENTS[name](out, engine, quick, workers)
    report.seconds = time.perf_counter() - t0
    report.out = out
    report.command = _command(name, engine, quick, out)
    (out / "report.md").write_text(report.markdown())
    return report


def _esc(text: str) -> str:
    return text.replace("|", "\\|")
