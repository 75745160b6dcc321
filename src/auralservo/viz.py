"""Figures of runs. Plotting lives here, apart from the models; matplotlib is imported lazily."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from .simulation.results import RunList, RunResult

__all__ = [
    "plot_trajectory",
    "plot_features",
    "plot_diagnostics",
    "plot_runs",
    "save_figure",
]


def _pyplot():
    import matplotlib

    if matplotlib.get_backend().lower() not in ("agg", "module://matplotlib_inline.backend_inline"):
        try:
            matplotlib.use("Agg")
        except Exception:  # pragma: no cover - a GUI backend already in use
            pass
    import matplotlib.pyplot as plt

    return plt


def _draw_rooms(ax: Any, rooms: Any) -> None:
    """Rooms as rectangles (x0, y0, width, depth), or objects with ``origin`` and ``size``,
    labelled with their name and RT60."""
    from matplotlib.patches import Rectangle

    for room in rooms or ():
        if hasattr(room, "origin") and hasattr(room, "size"):
            (x0, y0), (w, h) = room.origin[:2], room.size[:2]
            label = getattr(room, "name", "") or ""
            rt60 = getattr(room, "rt60", None)
            label = (f"{label}, RT60 {rt60:.2f} s" if label else f"RT60 {rt60:.2f} s") if (
                rt60
            ) else (label or None)  # fmt: skip
        else:
            x0, y0, w, h = room
            label = None
        ax.add_patch(Rectangle((x0, y0), w, h, fill=False, lw=1.2, ec="0.4"))
        if label:
            ax.text(x0 + 0.05, y0 + h - 0.05, label, va="top", fontsize=8, color="0.4")


def plot_trajectory(
    result: RunResult, ax: Any = None, rooms: Any = None, arrows: int = 12, title: str | None = None
) -> Any:
    """Top view: rooms (rectangles with x0, y0, width, depth, or objects with ``origin``
    and ``size``), the source path, the robot path with its heading. Returns the axes."""
    plt = _pyplot()
    if ax is None:
        _, ax = plt.subplots(figsize=(6.4, 5.2))
    _draw_rooms(ax, rooms)
    mids = np.array(
        [[p[0] + result.mics.offset * math.cos(p[2]), p[1] + result.mics.offset * math.sin(p[2])]
         for p in result.pose]
    )  # fmt: skip
    ax.plot(result.source[:, 0], result.source[:, 1], "-", color="tab:red", lw=1.5, label="source")
    ax.plot(result.source[0, 0], result.source[0, 1], "*", color="tab:red", ms=12)
    ax.plot(mids[:, 0], mids[:, 1], "-", color="tab:blue", lw=1.5, label="robot (mic midpoint)")
    ax.plot(mids[0, 0], mids[0, 1], "o", color="tab:blue", ms=6, label="start")
    idx = np.unique(np.linspace(0, len(result) - 1, max(arrows, 2)).astype(int))
    th = result.pose[idx, 2]
    ax.quiver(mids[idx, 0], mids[idx, 1], np.cos(th), np.sin(th), color="tab:blue",
              angles="xy", scale_units="xy", scale=4.0, width=0.004)  # fmt: skip
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(title or "Trajectory")
    return ax


def plot_features(result: RunResult, fig: Any = None) -> Any:
    """rho and rho*, E/E*, and the command over time. Returns the figure."""
    plt = _pyplot()
    if fig is None:
        fig = plt.figure(figsize=(7.0, 6.4))
    axes = fig.subplots(3, 1, sharex=True)
    t = result.t
    axes[0].plot(t, result.rho, color="tab:purple", label="rho = E_right / E_left")
    if result.desired.get("rho") is not None:
        axes[0].axhline(result.desired["rho"], ls="--", color="0.3", label="rho*")
    axes[0].set_ylabel("ILD rho")
    e_star = result.desired.get("energy")
    if e_star:
        axes[1].plot(t, result.energy / e_star, color="tab:green", label="E_M / E*")
        axes[1].axhline(1.0, ls="--", color="0.3", label="desired")
        axes[1].set_yscale("log")
    else:
        axes[1].plot(t, result.energy, color="tab:green", label="E_M")
    axes[1].set_ylabel("energy")
    axes[2].plot(t, result.u, label="u [m/s]")
    axes[2].plot(t, result.omega, label="omega [rad/s]")
    axes[2].set_ylabel("command")
    axes[2].set_xlabel("t [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    return fig


def plot_diagnostics(result: RunResult, fig: Any = None) -> Any:
    """Feature errors, the gain lambda, |det J-hat| and the estimate (x-hat, y-hat) over
    time, with the steps whose status was not ``ok`` marked. Returns the figure."""
    plt = _pyplot()
    if fig is None:
        fig = plt.figure(figsize=(7.5, 7.0))
    axes = fig.subplots(4, 1, sharex=True)
    t = result.t
    if result.errors is not None:
        for k, name in enumerate(result.feature_names):
            axes[0].plot(t, result.errors[:, k], label=f"e_{name}")
    axes[0].axhline(0.0, color="0.5", lw=0.8)
    axes[0].set_ylabel("error")
    if result.gain is not None:
        axes[1].plot(t, result.gain, color="tab:orange", label="lambda")
    axes[1].set_ylabel("gain")
    if result.determinant is not None:
        axes[2].semilogy(t, np.abs(result.determinant), color="tab:brown", label="|det J-hat|")
    axes[2].set_ylabel("|det J|")
    if result.estimate is not None:
        axes[3].plot(t, result.estimate[:, 0], label="x-hat")
        axes[3].plot(t, result.estimate[:, 1], label="y-hat")
    axes[3].set_ylabel("estimate [m]")
    axes[3].set_xlabel("t [s]")
    flagged = np.array([s != "ok" for s in result.status], dtype=bool)
    for ax in axes:
        if flagged.any():
            lo, hi = ax.get_ylim()
            ax.fill_between(t, lo, hi, where=flagged, color="0.85", step="mid", zorder=0)
            ax.set_ylim(lo, hi)
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    return fig


_OUTCOME_COLOURS = {"converged": "tab:green", "collision": "tab:red", "timeout": "tab:orange"}


def plot_runs(
    runs: RunList | Sequence[RunResult],
    ax: Any = None,
    rooms: Any = None,
    title: str | None = None,
    labels: Sequence[str] | None = None,
) -> Any:
    """Top view of many runs: each robot path (the microphone midpoint) with its start,
    the sources, the rooms. Paths are coloured by outcome, or one colour per run with
    ``labels`` in the legend. Returns the axes."""
    plt = _pyplot()
    if ax is None:
        _, ax = plt.subplots(figsize=(6.4, 5.2))
    _draw_rooms(ax, rooms)
    seen: set[str] = set()
    for i, run in enumerate(runs):
        if labels is None:
            kind = run.outcome.kind
            label, colour = (kind if kind not in seen else None), _OUTCOME_COLOURS.get(kind, "0.4")
            seen.add(kind)
        else:
            label, colour = (labels[i] if i < len(labels) else None), None
        mid = run.mic_midpoint
        (line,) = ax.plot(mid[:, 0], mid[:, 1], "-", lw=1.0, color=colour, label=label)
        ax.plot(mid[0, 0], mid[0, 1], "o", ms=3, color=line.get_color())
        ax.plot(run.source[:, 0], run.source[:, 1], "-", color="tab:purple", lw=0.8)
        ax.plot(run.source[-1, 0], run.source[-1, 1], "*", color="tab:purple", ms=10)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.3)
    if seen or labels:
        ax.legend(loc="best", fontsize=8)
    if title:
        ax.set_title(title)
    return ax


def save_figure(obj: Any, path: Any, dpi: int = 120) -> None:
    """Save an axes' or a figure's figure to ``path`` and close it."""
    plt = _pyplot()
    fig = obj.figure if hasattr(obj, "figure") and not hasattr(obj, "savefig") else obj
    fig.savefig(path, dpi=dpi, bbox_inches="tight")
    plt.close(fig)
