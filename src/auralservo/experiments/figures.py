"""Figures of sweeps and experiments: heat maps, curves against a grid key, trajectories and
time series of several runs. Plotting only; matplotlib is imported lazily."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..viz import _pyplot, plot_runs, save_figure

__all__ = ["heatmap", "curves", "sweep_figures", "trajectories", "time_series", "save_figure",
           "compare_figures"]  # fmt: skip


def _levels(values: Sequence[Any]) -> list[Any]:
    """The distinct values, sorted when they can be (numbers, strings), else as they come
    (start poses, tables)."""
    out: list[Any] = []
    for v in values:
        if v not in out:
            out.append(v)
    try:
        return sorted(out)
    except TypeError:
        return out


def _grid(summary: Sequence[dict[str, Any]], row_key: str, col_key: str, value: str):
    rows = _levels([r[row_key] for r in summary])
    cols = _levels([r[col_key] for r in summary])
    grid = np.full((len(rows), len(cols)), np.nan)
    for r in summary:
        grid[rows.index(r[row_key]), cols.index(r[col_key])] = float(r[value])
    return rows, cols, grid


def heatmap(summary: Sequence[dict[str, Any]], row_key: str, col_key: str, value: str,
            title: str = "", label: str = "", fmt: str = "{:.1f}",
            ax: Any = None) -> Any:  # fmt: skip
    """A grid-cell table as a heat map, each cell annotated with its value."""
    plt = _pyplot()
    rows, cols, grid = _grid(summary, row_key, col_key, value)
    if ax is None:
        _, ax = plt.subplots(figsize=(1.0 + 0.9 * len(cols), 0.8 + 0.55 * len(rows)))
    im = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis")
    ax.set_xticks(range(len(cols)), [f"{c:g}" if isinstance(c, float) else str(c) for c in cols])
    ax.set_yticks(range(len(rows)), [f"{r:g}" if isinstance(r, float) else str(r) for r in rows])
    ax.set_xlabel(col_key)
    ax.set_ylabel(row_key)
    finite = grid[np.isfinite(grid)]
    mid = float(np.median(finite)) if len(finite) else 0.0
    for i in range(len(rows)):
        for j in range(len(cols)):
            if math.isfinite(grid[i, j]):
                ax.text(j, i, fmt.format(grid[i, j]), ha="center", va="center", fontsize=8,
                        color="black" if grid[i, j] > mid else "white")  # fmt: skip
    ax.figure.colorbar(im, ax=ax, label=label or value)
    if title:
        ax.set_title(title, fontsize=10)
    return ax


def curves(summary: Sequence[dict[str, Any]], x_key: str, value: str, group_key: str | None = None,
           spread: str | None = None, ax: Any = None, ylabel: str = "") -> Any:  # fmt: skip
    """``value`` against ``x_key``, one curve per value of ``group_key``."""
    plt = _pyplot()
    if ax is None:
        _, ax = plt.subplots(figsize=(5.6, 3.6))
    groups = _levels([r[group_key] for r in summary]) if group_key else [None]
    for g in groups:
        rs = [r for r in summary if group_key is None or r[group_key] == g]
        levels = _levels([r[x_key] for r in rs])
        rs.sort(key=lambda r: levels.index(r[x_key]))
        numeric = all(isinstance(v, int | float) for v in levels)
        x = [r[x_key] if numeric else str(r[x_key]) for r in rs]
        y = np.array([float(r[value]) for r in rs])
        label = None if g is None else f"{group_key} = {g}"
        if spread:
            s = np.array([float(r[spread]) for r in rs])
            ax.errorbar(x, y, yerr=s, marker="o", ms=3, capsize=2, label=label)
        else:
            ax.plot(x, y, marker="o", ms=3, label=label)
    ax.set_xlabel(x_key)
    ax.set_ylabel(ylabel or value)
    ax.grid(True, alpha=0.3)
    if group_key:
        ax.legend(fontsize=7)
    return ax


def sweep_figures(result: Any, out: str | Path) -> list[Path]:
    """The standard figures of a sweep: success rate (with its 95 % interval) and mean
    |final bearing| by grid cell, as heat maps for two keys or curves for one."""
    out = Path(out)
    keys = result.sweep.keys
    summary = result.summary
    paths: list[Path] = []
    if len(keys) >= 2:
        rest = keys[2:]
        if rest:  # only the first value of each further key
            first = {k: summary[0][k] for k in rest}
            summary = [r for r in summary if all(r[k] == v for k, v in first.items())]
        for value, name, label, fmt in (
            ("success_rate", "success.png", "success rate", "{:.2f}"),
            ("abs_final_bearing_deg_mean", "bearing.png", "mean |final bearing| [deg]", "{:.1f}"),
        ):
            ax = heatmap(summary, keys[0], keys[1], value, label=label, fmt=fmt)
            save_figure(ax, out / name)
            paths.append(out / name)
    elif len(keys) == 1:
        plt = _pyplot()
        fig, (a, b) = plt.subplots(1, 2, figsize=(9.5, 3.4))
        levels = _levels([r[keys[0]] for r in summary])
        rs = sorted(summary, key=lambda r: levels.index(r[keys[0]]))
        numeric = all(isinstance(v, int | float) for v in levels)
        x = [r[keys[0]] if numeric else str(r[keys[0]]) for r in rs]
        rate = np.array([r["success_rate"] for r in rs])
        lo = rate - np.array([r["success_lo95"] for r in rs])
        hi = np.array([r["success_hi95"] for r in rs]) - rate
        a.errorbar(x, rate, yerr=[lo, hi], marker="o", capsize=3)
        a.set_ylim(-0.05, 1.05)
        a.set_xlabel(keys[0])
        a.set_ylabel("success rate (95 % Wilson)")
        curves(rs, keys[0], "abs_final_bearing_deg_mean", spread="abs_final_bearing_deg_std",
               ax=b, ylabel="|final bearing| [deg]")  # fmt: skip
        a.grid(True, alpha=0.3)
        save_figure(fig, out / "sweep.png")
        paths.append(out / "sweep.png")
    return paths


def trajectories(runs: Sequence[Any], rooms: Any = None, labels: Sequence[str] = (),
                 title: str = "", ax: Any = None) -> Any:  # fmt: skip
    """Top view of runs, one colour per run (see :func:`auralservo.viz.plot_runs`)."""
    return plot_runs(runs, ax=ax, rooms=rooms, title=title or None, labels=list(labels))


def time_series(runs: Sequence[Any], labels: Sequence[str] = (), desired_distance: float | None
                = None, title: str = "") -> Any:  # fmt: skip
    """Distance and bearing to the source, and each feature error, over time."""
    plt = _pyplot()
    names = list(runs[0].feature_names) if runs else []
    fig, axes = plt.subplots(2 + len(names), 1, figsize=(7.0, 2.0 * (2 + len(names))),
                             sharex=True)  # fmt: skip
    for i, run in enumerate(runs):
        label = labels[i] if i < len(labels) else None
        axes[0].plot(run.t, run.distance, lw=1.0, label=label)
        axes[1].plot(run.t, run.bearing_deg, lw=1.0)
        for k, name in enumerate(names):
            axes[2 + k].plot(run.t, run.error(name), lw=1.0)
    if desired_distance is not None:
        axes[0].axhline(desired_distance, color="0.5", ls="--", lw=0.8)
    axes[0].set_ylabel("distance [m]")
    axes[1].set_ylabel("bearing [deg]")
    axes[1].axhline(0.0, color="0.5", ls="--", lw=0.8)
    for k, name in enumerate(names):
        axes[2 + k].set_ylabel(f"error e_{name}")
        axes[2 + k].axhline(0.0, color="0.5", ls="--", lw=0.8)
    axes[-1].set_xlabel("t [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    if labels:
        axes[0].legend(fontsize=7, loc="best")
    if title:
        axes[0].set_title(title, fontsize=10)
    return fig


def compare_figures(result: Any, out: str | Path) -> list[Path]:
    """The figures of ``auralservo compare``: sample trajectories of each method on the
    first scenario, overlaid (coloured by outcome), and the success rate against RT60
    (with the 95 % interval) when the RT60 scenario ran."""
    from .build import build_environment
    from .compare import SCENARIOS, summary_table

    plt = _pyplot()
    out = Path(out)
    paths: list[Path] = []
    if result.samples:
        methods = list(result.samples)
        first = result.scenarios[0]
        env = build_environment(SCENARIOS[first].factory(result.quick, 0).scenario)
        rooms = env.zones if env is not None else None
        fig, axes = plt.subplots(1, len(methods), figsize=(3.6 * len(methods), 3.6),
                                 squeeze=False)  # fmt: skip
        for ax, m in zip(axes[0], methods):
            plot_runs(result.samples[m], ax=ax, rooms=rooms, title=m)
        fig.tight_layout()
        path = out / f"trajectories-{first}.png"
        save_figure(fig, path)
        plt.close(fig)
        paths.append(path)
    if "rt60" in result.scenarios:
        sweep = SCENARIOS["rt60"].factory(result.quick, 0)
        rows = []
        for cell, values in enumerate(sweep.cells):
            for r in summary_table(result, "rt60", cell):
                rows.append({**r, "rt60": float(values[0])})
        fig, ax = plt.subplots(figsize=(5.6, 3.6))
        for m in result.methods:
            rs = [r for r in rows if r["method"] == m]
            x = [r["rt60"] for r in rs]
            y = np.array([r["success_rate"] for r in rs])
            lo = np.array([r["success_lo95"] for r in rs])
            hi = np.array([r["success_hi95"] for r in rs])
            (line,) = ax.plot(x, 100 * y, "o-", label=m)
            ax.fill_between(x, 100 * lo, 100 * hi, color=line.get_color(), alpha=0.12)
        ax.set_xlabel("RT60 (s)")
        ax.set_ylabel("success rate (%)")
        ax.set_ylim(-2, 102)
        ax.legend(fontsize=7)
        fig.tight_layout()
        path = out / "success-vs-rt60.png"
        save_figure(fig, path)
        plt.close(fig)
        paths.append(path)
    return paths
