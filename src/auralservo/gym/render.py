"""A top view of an episode as an RGB array (matplotlib's Agg canvas, no display needed)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

__all__ = ["top_view"]


def top_view(
    rooms: Sequence[tuple[tuple[float, float], tuple[float, float]]],
    source: np.ndarray,
    path: np.ndarray,
    offset: float,
    size: tuple[int, int] = (480, 400),
    source_path: np.ndarray | None = None,
) -> np.ndarray:
    """(height, width, 3) uint8 image: rooms ((origin, size) in m), source, path, robot.

    The robot is drawn at the last pose of ``path`` ((k, 3) poses of the wheel axis), with
    an arrow along its heading to its microphone midpoint (``offset`` ahead). A moving
    source's positions so far, ``source_path`` ((k, 2)), are drawn as a dashed line.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Rectangle

    dpi = 80
    fig = Figure(figsize=(size[0] / dpi, size[1] / dpi), dpi=dpi)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    xs, ys = [float(source[0])], [float(source[1])]
    for (ox, oy), (lx, ly) in rooms:
        ax.add_patch(Rectangle((ox, oy), lx, ly, fill=False, lw=2, color="0.3"))
        xs += [ox, ox + lx]
        ys += [oy, oy + ly]
    path = np.asarray(path, dtype=float).reshape(-1, 3)
    if path.size:
        ax.plot(path[:, 0], path[:, 1], "-", color="tab:blue", lw=1.5)
        x, y, th = path[-1]
        ax.plot([x], [y], "o", color="tab:blue")
        reach = max(offset, 0.2)
        tip = (x + reach * math.cos(th), y + reach * math.sin(th))
        ax.annotate("", xy=tip, xytext=(x, y),
                    arrowprops={"arrowstyle": "->", "color": "tab:blue"})  # fmt: skip
        xs += list(path[:, 0])
        ys += list(path[:, 1])
    if source_path is not None and len(source_path) > 1:
        trail = np.asarray(source_path, dtype=float).reshape(-1, 2)
        ax.plot(trail[:, 0], trail[:, 1], "--", color="tab:red", lw=1.2)
        xs += list(trail[:, 0])
        ys += list(trail[:, 1])
    ax.plot([source[0]], [source[1]], "*", ms=14, color="tab:red")
    pad = 0.3
    ax.set_xlim(min(xs) - pad, max(xs) + pad)
    ax.set_ylim(min(ys) - pad, max(ys) + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    fig.tight_layout()
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[:, :, :3].copy()
