"""Results of closed-loop runs, as data: arrays, every step's diagnostics, the outcome,
a summary, ``to_csv`` and ``plot``; and :class:`RunList` for many runs.

In the manner of python-control's TimeResponseData: a run returns a :class:`RunResult`;
nothing is printed or written unless asked.
"""

from __future__ import annotations

import csv
import math
from collections import deque
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from ..core.geometry import MicPair

if TYPE_CHECKING:
    from ..core.servo import Servo, ServoStep
    from ..loop import Observation, Transition

__all__ = [
    "RunResult",
    "RunList",
    "RunRecorder",
    "Outcome",
    "CSV_COLUMNS",
    "DIAGNOSTIC_COLUMNS",
    "csv_columns",
    "csv_row",
    "step_row",
    "DISTANCE_TOL",
    "BEARING_TOL_DEG",
]

#: The one success metric of every run, sweep and experiment: an episode converged when it
#: ends within this fraction of the desired distance ...
DISTANCE_TOL = 0.10
#: ... and within this many degrees of bearing (the source straight ahead of M).
BEARING_TOL_DEG = 5.0

#: The first columns of ``trajectory.csv``; poses are of the wheel-axis centre, energies
#: are window mean squares, rho = E_right / E_left, energy = (E_left + E_right) / 2.
CSV_COLUMNS = (
    "t", "x", "y", "theta", "source_x", "source_y",
    "e_left", "e_right", "rho", "energy", "u", "omega",
)  # fmt: skip
#: Then the servo's diagnostics: its status, the gain lambda, det J-hat (eq. 42), the
#: estimate (x-hat, y-hat), and for each feature NAME its value ``s_NAME`` and error ``e_NAME``.
DIAGNOSTIC_COLUMNS = ("status", "gain", "det_j", "x_hat", "y_hat")

_NAN = float("nan")


def csv_columns(feature_names: Sequence[str]) -> tuple[str, ...]:
    """All columns of a run's CSV for a task with these features."""
    per_feature = [c for name in feature_names for c in (f"s_{name}", f"e_{name}")]
    return (*CSV_COLUMNS, *DIAGNOSTIC_COLUMNS, *per_feature)


def csv_row(values: Iterable[Any]) -> list[str]:
    """One CSV row: floats written exactly (``repr``), strings as they are."""
    return [v if isinstance(v, str) else repr(float(v)) for v in values]


class Outcome(NamedTuple):
    """How a run ended: ``"converged"`` (``time`` is when it settled for good),
    ``"collision"`` (when it hit a wall) or ``"timeout"`` (when the duration ran out)."""

    kind: str
    time: float

    @property
    def success(self) -> bool:
        return self.kind == "converged"


def step_row(observation: Observation, step: ServoStep) -> tuple[Any, ...]:
    """One step in the order of :func:`csv_columns` for the step's features."""
    truth = observation.truth
    if truth is None:
        pose, source = (_NAN, _NAN, _NAN), (_NAN, _NAN)
    else:
        pose, source = tuple(truth.pose), tuple(truth.source)
    e_left, e_right = observation.left, observation.right
    rho = e_right / e_left if e_left > 0 else _NAN
    est = step.estimate
    x_hat, y_hat = (est.x, est.y) if est is not None else (_NAN, _NAN)
    n = len(step.names)
    values = step.features or (_NAN,) * n
    errors = step.error or (_NAN,) * n
    per_feature = [v for pair in zip(values, errors) for v in pair]
    det = step.determinant if step.jacobian else _NAN
    return (observation.t, *pose, *source, e_left, e_right, rho, 0.5 * e_left + 0.5 * e_right,
            step.command[0], step.command[1], step.status.value, step.gain, det, x_hat, y_hat,
            *per_feature)  # fmt: skip


@dataclass(frozen=True)
class RunResult:
    """A closed-loop run: one row per control step.

    ``pose`` is (n, 3) of (x, y, theta) of the wheel-axis centre *when the energies were
    measured*; ``u``, ``omega`` are the commands computed from them and applied next. Pose
    and source are NaN where the world had no ground truth (a live robot). ``features``
    and ``errors`` are (n, k) in the order of ``feature_names``, NaN on steps where the
    servo stopped before computing them; ``gain``, ``determinant`` and ``estimate``
    (n, 2) likewise. ``end_reason`` is why the world ended the run ("timeout",
    "collision", ...) at ``end_time``.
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
    feature_names: tuple[str, ...] = ()
    features: np.ndarray | None = None
    errors: np.ndarray | None = None
    gain: np.ndarray | None = None
    determinant: np.ndarray | None = None
    estimate: np.ndarray | None = None
    end_reason: str = "timeout"
    end_time: float | None = None

    def __len__(self) -> int:
        return len(self.t)

    # -- measured -----------------------------------------------------------------------
    @property
    def rho(self) -> np.ndarray:
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(
                self.e_left > 0, self.e_right / np.where(self.e_left > 0, self.e_left, 1), np.nan
            )

    @property
    def energy(self) -> np.ndarray:
        return 0.5 * self.e_left + 0.5 * self.e_right

    def feature(self, name: str) -> np.ndarray:
        """The values of feature ``name`` at every step."""
        return self._column(self.features, name)

    def error(self, name: str) -> np.ndarray:
        """The errors of feature ``name`` at every step."""
        return self._column(self.errors, name)

    def _column(self, table: np.ndarray | None, name: str) -> np.ndarray:
        if name not in self.feature_names or table is None:
            raise KeyError(f"no feature {name!r}; this run has {list(self.feature_names)}")
        return table[:, self.feature_names.index(name)]

    # -- ground truth -------------------------------------------------------------------
    @property
    def mic_midpoint(self) -> np.ndarray:
        """(n, 2) world positions of the microphone midpoint M."""
        off = self.mics.offset
        th = self.pose[:, 2]
        return np.column_stack(
            [self.pose[:, 0] + off * np.cos(th), self.pose[:, 1] + off * np.sin(th)]
        )

    @property
    def distance(self) -> np.ndarray:
        """Distance from the microphone midpoint M to the source at each step."""
        return np.hypot(*(self.source - self.mic_midpoint).T)

    @property
    def bearing_deg(self) -> np.ndarray:
        """Bearing of the source from M, degrees, counter-clockwise from forward."""
        d = self.source - self.mic_midpoint
        th = self.pose[:, 2]
        c, s = np.cos(th), np.sin(th)
        x_s, y_s = d[:, 0] * s - d[:, 1] * c, d[:, 0] * c + d[:, 1] * s
        return np.degrees(np.arctan2(-x_s, y_s))

    @property
    def has_truth(self) -> bool:
        return bool(len(self) and np.isfinite(self.pose).all())

    @property
    def final_distance(self) -> float:
        return float(self.distance[-1]) if len(self) else _NAN

    @property
    def final_bearing_deg(self) -> float:
        return float(self.bearing_deg[-1]) if len(self) else _NAN

    # -- success ------------------------------------------------------------------------
    def _within(self, distance_tol: float, bearing_tol_deg: float) -> np.ndarray:
        ok = np.abs(self.bearing_deg) <= bearing_tol_deg
        if self.desired_distance is not None:
            ok &= np.abs(self.distance - self.desired_distance) <= (
                distance_tol * self.desired_distance
            )
        return ok

    def converged(
        self, distance_tol: float = DISTANCE_TOL, bearing_tol_deg: float = BEARING_TOL_DEG
    ) -> bool:
        """Final distance within ``distance_tol`` (relative) of the desired one, and bearing
        within ``bearing_tol_deg``. Without a desired distance only the bearing counts.
        Without ground truth (a live run), whether the features converged."""
        if not self.has_truth:
            return self.features_converged()
        return bool(len(self) and self._within(distance_tol, bearing_tol_deg)[-1])

    def failed_conditions(
        self, distance_tol: float = DISTANCE_TOL, bearing_tol_deg: float = BEARING_TOL_DEG
    ) -> tuple[str, ...]:
        """Which conditions of :meth:`converged` the final step misses: ``"distance"``,
        ``"bearing"``, both, or none (also none without ground truth)."""
        if not self.has_truth:
            return ()
        failed = []
        if self.desired_distance is not None and not (
            abs(self.final_distance - self.desired_distance)
            <= distance_tol * self.desired_distance
        ):
            failed.append("distance")
        if not abs(self.final_bearing_deg) <= bearing_tol_deg:
            failed.append("bearing")
        return tuple(failed)

    def settling_time(
        self, distance_tol: float = DISTANCE_TOL, bearing_tol_deg: float = BEARING_TOL_DEG
    ) -> float:
        """The time from which the run stays converged to its end; NaN if it never does."""
        if not self.has_truth:
            return _NAN
        ok = self._within(distance_tol, bearing_tol_deg)
        if not len(ok) or not ok[-1]:
            return _NAN
        bad = np.flatnonzero(~ok)
        return float(self.t[bad[-1] + 1]) if len(bad) else float(self.t[0])

    @property
    def outcome(self) -> Outcome:
        """Converged (and when it settled), collision (when), or timeout (when it ran out),
        with the default tolerances (:data:`DISTANCE_TOL`, :data:`BEARING_TOL_DEG`)."""
        return self.judge()

    def judge(
        self, distance_tol: float = DISTANCE_TOL, bearing_tol_deg: float = BEARING_TOL_DEG
    ) -> Outcome:
        """The :attr:`outcome` with other tolerances."""
        end = self.end_time if self.end_time is not None else (
            float(self.t[-1]) if len(self) else 0.0
        )  # fmt: skip
        if self.end_reason == "collision":
            return Outcome("collision", end)
        if self.converged(distance_tol, bearing_tol_deg):
            settled = self.settling_time(distance_tol, bearing_tol_deg)
            return Outcome("converged", settled if math.isfinite(settled) else end)
        return Outcome("timeout", end)

    def features_converged(self, tol: float = 0.05, window: float = 1.0) -> bool:
        """s -> s*: over the last ``window`` seconds the medians of |rho / rho* - 1| and of
        |E / E* - 1| are within ``tol``. With a directional source, or a biased
        reverberant ILD, this can hold at a pose that does not face the source."""
        if not len(self):
            return False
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
        half = self.t >= 0.5 * self.t[-1] if len(self) else np.zeros(0, bool)
        outcome = self.outcome
        status, counts = np.unique(np.asarray(self.status, dtype=str), return_counts=True)
        return {
            "outcome": outcome.kind,
            "outcome_time_s": outcome.time,
            "final_distance_m": self.final_distance,
            "desired_distance_m": self.desired_distance,
            "final_bearing_deg": self.final_bearing_deg,
            "converged": self.converged(),
            "failed": "+".join(self.failed_conditions()),
            "distance_tol": DISTANCE_TOL,
            "bearing_tol_deg": BEARING_TOL_DEG,
            "features_converged": self.features_converged(),
            "settling_time_s": _none_if_nan(self.settling_time()),
            "steps": len(self),
            "mean_distance_second_half_m": _mean(self.distance[half]),
            "mean_abs_bearing_second_half_deg": _mean(np.abs(self.bearing_deg[half])),
            "duration_s": float(self.t[-1]) if len(self) else 0.0,
            "desired_rho": self.desired.get("rho"),
            "desired_energy": self.desired.get("energy"),
            "status_counts": {str(s): int(c) for s, c in zip(status, counts)},
            **{k: v for k, v in self.metadata.items() if isinstance(v, (int, float, str, bool))},
        }

    # -- output -------------------------------------------------------------------------
    @property
    def columns(self) -> tuple[str, ...]:
        return csv_columns(self.feature_names)

    def rows(self) -> np.ndarray:
        """The run's measured columns as an (n, 12) array in the order of :data:`CSV_COLUMNS`."""
        return np.column_stack(
            [self.t, self.pose, self.source, self.e_left, self.e_right, self.rho, self.energy,
             self.u, self.omega]
        )  # fmt: skip

    def _table(self) -> list[list[Any]]:
        n, k = len(self), len(self.feature_names)
        nan2 = np.full((n, 2), np.nan)
        feats = self.features if self.features is not None else np.full((n, k), np.nan)
        errs = self.errors if self.errors is not None else np.full((n, k), np.nan)
        gain = self.gain if self.gain is not None else np.full(n, np.nan)
        det = self.determinant if self.determinant is not None else np.full(n, np.nan)
        est = self.estimate if self.estimate is not None else nan2
        base = self.rows()
        out = []
        for i in range(n):
            per_feature = [v for pair in zip(feats[i], errs[i]) for v in pair]
            out.append([*base[i], self.status[i], gain[i], det[i], *est[i], *per_feature])
        return out

    def to_csv(self, path: str | Path) -> Path:
        """Write the run with the columns of :func:`csv_columns`, diagnostics included."""
        path = Path(path)
        with path.open("w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(self.columns)
            writer.writerows(csv_row(row) for row in self._table())
        return path

    def plot(self, kind: str = "trajectory", ax: Any = None, **kwargs: Any) -> Any:
        """Plot the run: ``"trajectory"``, ``"features"`` or ``"diagnostics"``
        (see :mod:`auralservo.viz`)."""
        from .. import viz

        if kind == "trajectory":
            return viz.plot_trajectory(self, ax=ax, **kwargs)
        if kind == "features":
            return viz.plot_features(self, **kwargs)
        if kind == "diagnostics":
            return viz.plot_diagnostics(self, **kwargs)
        raise ValueError(
            f"unknown plot kind {kind!r}; choose 'trajectory', 'features' or 'diagnostics'"
        )


def _mean(values: np.ndarray) -> float | None:
    return float(np.mean(values)) if len(values) else None


def _none_if_nan(value: float) -> float | None:
    return value if math.isfinite(value) else None


class RunRecorder:
    """Collects a run step by step for :func:`~auralservo.loop.drive`."""

    def __init__(
        self,
        servo: Servo,
        desired_distance: float | None = None,
        metadata: dict | None = None,
        keep_last: int | None = None,
    ) -> None:
        if keep_last is not None and (isinstance(keep_last, bool) or int(keep_last) < 1):
            raise ValueError(f"keep_last must be a positive number of steps, got {keep_last!r}")
        self._servo = servo
        self._names = servo.task.names
        self._desired_distance = desired_distance
        self._metadata = dict(metadata or {})
        self._steps: deque[tuple] = deque(maxlen=keep_last)
        self._end_reason = "timeout"
        self._end_time: float | None = None

    def record(self, observation: Observation, step: ServoStep) -> None:
        self._steps.append((observation, step))  # unpacked once, in result()

    def end(self, transition: Transition) -> None:
        self._end_reason = transition.reason or (
            "timeout" if transition.truncated else "terminated"
        )
        self._end_time = float(transition.observation.t)
        if self._end_reason == "collision":
            self._metadata["collision_time"] = self._end_time

    def result(self) -> RunResult:
        steps, k = self._steps, len(self._names)
        n = len(steps)
        nan3, nan2 = np.full(3, np.nan), np.full(2, np.nan)
        pose = np.empty((n, 3))
        source = np.empty((n, 2))
        scalars = np.empty((n, 7))  # t, e_left, e_right, u, omega, gain, det J-hat
        features, errors = np.full((n, k), np.nan), np.full((n, k), np.nan)
        estimate = np.full((n, 2), np.nan)
        status = []
        for i, (obs, step) in enumerate(steps):
            truth = obs.truth
            pose[i] = nan3 if truth is None else truth.pose
            source[i] = nan2 if truth is None else truth.source
            computed = bool(step.features)
            scalars[i] = (obs.t, obs.left, obs.right, step.command[0], step.command[1],
                          step.gain if computed else np.nan,
                          step.determinant if step.jacobian else np.nan)  # fmt: skip
            if computed:
                features[i], errors[i] = step.features, step.error
            if step.estimate is not None:
                estimate[i] = step.estimate
            status.append(step.status.value)
        return RunResult(
            t=scalars[:, 0].copy(),
            pose=pose,
            source=source,
            e_left=scalars[:, 1].copy(),
            e_right=scalars[:, 2].copy(),
            u=scalars[:, 3].copy(),
            omega=scalars[:, 4].copy(),
            status=tuple(status),
            mics=self._servo.mics,
            desired=self._servo.desired,
            desired_distance=self._desired_distance,
            metadata=self._metadata,
            feature_names=self._names,
            features=features,
            errors=errors,
            gain=scalars[:, 5].copy(),
            determinant=scalars[:, 6].copy(),
            estimate=estimate,
            end_reason=self._end_reason,
            end_time=self._end_time,
        )


class RunList(Sequence[RunResult]):
    """Many runs (a sweep, a grid of starts): a summary table, ``to_csv`` and a plot."""

    def __init__(self, runs: Iterable[RunResult] = (), labels: Iterable[str] | None = None):
        self._runs = list(runs)
        self._labels = (
            list(labels) if labels is not None else [str(i) for i in range(len(self._runs))]
        )
        if len(self._labels) != len(self._runs):
            raise ValueError(f"{len(self._labels)} labels for {len(self._runs)} runs")

    def __len__(self) -> int:
        return len(self._runs)

    def __getitem__(self, index):  # type: ignore[override]
        if isinstance(index, slice):
            return RunList(self._runs[index], self._labels[index])
        return self._runs[index]

    @property
    def labels(self) -> list[str]:
        return list(self._labels)

    def append(self, run: RunResult, label: str | None = None) -> None:
        self._runs.append(run)
        self._labels.append(str(len(self._runs) - 1) if label is None else label)

    def summary(self) -> list[dict[str, Any]]:
        """One row per run: its label, outcome and the figures of :meth:`RunResult.summary`."""
        rows = []
        for label, run in zip(self._labels, self._runs):
            s = run.summary()
            s.pop("status_counts", None)
            rows.append({"label": label, **s})
        return rows

    def success_rate(self) -> float:
        """The fraction of runs whose outcome is ``converged``."""
        if not self._runs:
            return _NAN
        return sum(run.outcome.success for run in self._runs) / len(self._runs)

    def outcome_counts(self) -> dict[str, int]:
        counts: dict[str, int] = {"converged": 0, "collision": 0, "timeout": 0}
        for run in self._runs:
            counts[run.outcome.kind] = counts.get(run.outcome.kind, 0) + 1
        return counts

    def to_csv(self, path: str | Path) -> Path:
        """Write :meth:`summary` as a CSV, one row per run."""
        path = Path(path)
        rows = self.summary()
        columns: list[str] = []
        for row in rows:
            columns += [c for c in row if c not in columns]
        with path.open("w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=columns, restval="")
            writer.writeheader()
            writer.writerows(rows)
        return path

    def plot(self, ax: Any = None, **kwargs: Any) -> Any:
        """All trajectories on one top view, coloured by outcome (see :mod:`auralservo.viz`)."""
        from .. import viz

        return viz.plot_runs(self, ax=ax, **kwargs)
