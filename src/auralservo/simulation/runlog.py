"""A trajectory log written and flushed row by row, so a run that stops loses nothing."""

from __future__ import annotations

import csv
import os
from pathlib import Path
from types import TracebackType

import numpy as np

from ..core.servo import ServoStep
from .results import CSV_COLUMNS, csv_row, step_values

__all__ = ["TrajectoryLog"]


class TrajectoryLog:
    """CSV with the columns of :data:`~auralservo.results.CSV_COLUMNS`, one row per step.

    Use as ``on_step`` callback of :func:`~auralservo.simulation.simulate`; each row is
    flushed (and fsynced when ``fsync``) as it is written.
    """

    def __init__(self, path: str | Path, fsync: bool = False) -> None:
        self.path = Path(path)
        self._fh = self.path.open("w", newline="")
        self._writer = csv.writer(self._fh)
        self._writer.writerow(CSV_COLUMNS)
        self._fsync = fsync
        self._fh.flush()

    def __call__(
        self,
        t: float,
        pose: np.ndarray,
        source_xy: np.ndarray,
        energies: tuple[float, float],
        step: ServoStep,
    ) -> None:
        values = step_values(t, pose, source_xy, *energies, *step.command)
        self._writer.writerow(csv_row(values))
        self._fh.flush()
        if self._fsync:
            os.fsync(self._fh.fileno())

    def close(self) -> None:
        if not self._fh.closed:
            self._fh.close()

    def __enter__(self) -> TrajectoryLog:
        return self

    def __exit__(
        self, exc_type: type | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()
