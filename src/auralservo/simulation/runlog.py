"""A trajectory log written and flushed row by row, so a run that stops loses nothing."""

from __future__ import annotations

import csv
import os
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType

from ..core.servo import ServoStep
from ..loop import Observation
from .results import CSV_COLUMNS, csv_columns, csv_row, step_row

__all__ = ["TrajectoryLog"]


class TrajectoryLog:
    """CSV with the columns of :func:`~auralservo.simulation.results.csv_columns`, a row per
    step: what was heard, the command, and the servo's diagnostics.

    Use it as the ``on_step(observation, step)`` callback of
    :func:`~auralservo.loop.drive` or :func:`~auralservo.simulation.driver.simulate`; each
    row is flushed (and fsynced when ``fsync``) as it is written. The header names the
    task's features: give ``feature_names``, or it is taken from the first step.
    """

    def __init__(
        self, path: str | Path, fsync: bool = False, feature_names: Sequence[str] | None = None
    ) -> None:
        self.path = Path(path)
        self._fh = self.path.open("w", newline="")
        self._writer = csv.writer(self._fh)
        self._fsync = fsync
        self._header: tuple[str, ...] | None = None
        self.rows = 0
        if feature_names is not None:
            self._write_header(tuple(feature_names))

    def _write_header(self, names: tuple[str, ...]) -> None:
        self._header = csv_columns(names)
        self._writer.writerow(self._header)
        self._fh.flush()

    def __call__(self, observation: Observation, step: ServoStep) -> None:
        if self._header is None:
            self._write_header(step.names)
        self._writer.writerow(csv_row(step_row(observation, step)))
        self._fh.flush()
        if self._fsync:
            os.fsync(self._fh.fileno())
        self.rows += 1

    def close(self) -> None:
        if not self._fh.closed:
            if self._header is None:  # no step was logged: the file still says what it is
                self._writer.writerow(CSV_COLUMNS)
            self._fh.close()

    def __enter__(self) -> TrajectoryLog:
        return self

    def __exit__(
        self, exc_type: type | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()
