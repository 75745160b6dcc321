"""Results of closed-loop runs, as data: arrays, a summary, ``to_csv`` and ``plot``.

In the manner of python-control's TimeResponseData: a run returns a :class:`RunResult`;
nothing is printed or written unless asked.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..core.geometry import MicPair, mic_midpoint, source_in_mic_frame

__all__ = ["RunResult", "CSV_COLUMNS", "csv_row", "step_values"]

#: Columns of ``trajectory.csv``; poses are of the wheel-axis centre, energies are window
#: mean squares, rho = E_right / E_left, energy = (E_left + E_right) / 2.
CSV_COLUMNS = (
    "t", "x", "y", "theta", "source_x", "source_y",
    "e_left", "e_right", "rho", "energy", "u", "omega",
)  # fmt: skip


def csv_row(values) -> list[str]:
    """One CSV row, every value written exactly (``repr`` of the float)."""
    return [repr(float(v)) for v in values]


def step_values(t, pose, source_xy, e_left, e_right, u, omega) -> tuple[float, ...]:
    """One step in the order of :data:`CSV_COLUMNS` (rho and energy derived here)."""
    rho = e_right / e_left if e_left > 0 else float("nan")
    return (t, *pose, *source_xy, e_left, e_right, rho, 0.5 * e_left + 0.5 * e_right, u, omega)


@dataclass(frozen=True)
class RunResult:
    """A closed-loop run: one row per control step.

    ``pose`` is (n, 3) of (x, y, theta) of the wheel-axis centre *when the energies were
    measured*; ``u``, ``omega`` are the commands computed from them and applied next.
    """

    t: np.ndarray
    pose: np.ndarray
    source: np.ndarray
    e_left: np.ndarray
    e_right: np.ndarray
    u: np.ndarray
    omega: np.ndarray
    status: tuple[str, ...]
    mics: MicPair
    desired: dict[str, float | None]
    desired_distance: float | None = None
    metadata: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.t)

    @property
    def rho(self) -> np.ndarray:
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(
                self.e_left > 0, self.e_right / np.where(self.e_left > 0, self.e_left, 1), np.nan
            )

    @property
    def energy(self) -> np.ndarray:
        return 0.5 * self.e_left + 0.5 * self.e_right

    @property
    def distance(self) -> np.ndarray:
        """Distance from the microphone midpoint M to the source at each step."""
        mids = np.array([mic_midpoint(p, self.mics) for p in self.pose])
        return np.hypot(*(self.source - mids).T)

    @property
    def bearing_deg(self) -> np.ndarray:
        """Bearing of the source from M, degrees, counter-clockwise from forward."""
        out = np.empty(len(self))
        for k, (p, s) in enumerate(zip(self.pose, self.source)):
            x_s, y_s = source_in_mic_frame(p, s, self.mics)
            out[k] = math.degrees(math.atan2(-x_s, y_s))
        return out

    @property
    def final_distance(self) -> float:
        return float(self.distance[-1])

    @property
    def final_bearing_deg(self) -> float:
        return float(self.bearing_deg[-1])

    def converged(self, distance_tol: float = 0.05, bearing_tol_deg: float = 3.0) -> bool:
        """Final distance within ``distance_tol`` (relative) of the desired one, and bearing
        within ``bearing_tol_deg``. Without a desired distance only the bearing counts."""
        ok = abs(self.final_bearing_deg) <= bearing_tol_deg
        if self.desired_distance is not None:
            ok = ok and abs(self.final_distance - self.desired_distance) <= (
                distance_tol * self.desired_distance
            )
        return bool(ok)

    def features_converged(self, tol: float = 0.05, window: float = 1.0) -> bool:
        """s -> s*: over the last ``window`` seconds the medians of |rho / rho* - 1| and of
        |E / E* - 1| are within ``tol``. With a directional source, or a biased
        reverberant ILD, this can hold at a pose that does not face the source."""
        last = self.t >= self.t[-1] - window
        ok = True
        rho_star, e_star = self.desired.get("rho"), self.desired.get("energy")
        if rho_star:
            ok = ok and float(np.median(np.abs(self.rho[last] / rho_star - 1.0))) <= tol
        if e_star:
            ok = ok and float(np.median(np.abs(self.energy[last] / e_star - 1.0))) <= tol
        return bool(ok)

    def summary(self) -> dict[str, Any]:
        """The figures of ``summary.json``. For a moving source the second-half means of the
        distance and of |bearing| say how well it was followed."""
        half = self.t >= 0.5 * self.t[-1]
        return {
            "final_distance_m": self.final_distance,
            "desired_distance_m": self.desired_distance,
            "final_bearing_deg": self.final_bearing_deg,
            "converged": self.converged(),
            "features_converged": self.features_converged(),
            "steps": len(self),
            "mean_distance_second_half_m": float(np.mean(self.distance[half])),
            "mean_abs_bearing_second_half_deg": float(np.mean(np.abs(self.bearing_deg[half]))),
            "duration_s": float(self.t[-1]) if len(self) else 0.0,
            "desired_rho": self.desired.get("rho"),
            "desired_energy": self.desired.get("energy"),
            **{k: v for k, v in self.metadata.items() if isinstance(v, (int, float, str, bool))},
        }

    def rows(self) -> np.ndarray:
        """The run as an (n, 12) array in the order of :data:`CSV_COLUMNS`."""
        return np.column_stack(
            [self.t, self.pose, self.source, self.e_left, self.e_right, self.rho, self.energy,
             self.u, self.omega]
        )  # fmt: skip

    def to_csv(self, path: str | Path) -> Path:
        """Write ``trajectory.csv`` with the columns of :data:`CSV_COLUMNS`."""
        path = Path(path)
        with path.open("w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(CSV_COLUMNS)
            writer.writerows(csv_row(row) for row in self.rows())
        return path

    def plot(self, kind: str = "trajectory", ax: Any = None, **kwargs: Any) -> Any:
        """Plot the run (``"trajectory"`` or ``"features"``); see :mod:`auralservo.viz`."""
        from .. import viz

        if kind == "trajectory":
            return viz.plot_trajectory(self, ax=ax, **kwargs)
        if kind == "features":
            return viz.plot_features(self, **kwargs)
        raise ValueError(f"unknown plot kind {kind!r}; choose 'trajectory' or 'features'")
