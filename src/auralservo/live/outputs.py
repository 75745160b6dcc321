"""Where commands go without ROS: JSON lines on stdout, nowhere, and the terminal status.

Every output is a sink of :class:`~auralservo.live.report.Report` (``write``/``close``).
The ROS 2 publisher is in :mod:`auralservo.live.ros2_node`, loaded only when chosen.
"""

from __future__ import annotations

import json
import sys
import time
from typing import TextIO

from .report import Report, status_line

__all__ = ["NoOutput", "JsonLinesOutput", "StatusLine", "OUTPUTS"]

#: The choices of ``auralservo run --output``.
OUTPUTS = ("ros2", "json", "none")


class NoOutput:
    """Commands go nowhere (a dry run with logs, or replay)."""

    def write(self, report: Report) -> None:
        pass

    def close(self) -> None:
        pass


class JsonLinesOutput:
    """One JSON object per published command: time, features, errors, command and status."""

    def __init__(self, stream: TextIO | None = None) -> None:
        self.stream = stream if stream is not None else sys.stdout

    def write(self, report: Report) -> None:
        self.stream.write(json.dumps(report.as_dict(), allow_nan=False) + "\n")
        self.stream.flush()

    def close(self) -> None:
        self.stream.flush()


class StatusLine:
    """A one-line live status, redrawn in place on a terminal at most ``hz`` times a second."""

    def __init__(self, stream: TextIO | None = None, hz: float = 10.0) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.period = 1.0 / hz
        self._last = 0.0
        self._width = 0

    def write(self, report: Report) -> None:
        now = time.monotonic()
        if now - self._last < self.period and not report.reason:
            return
        self._last = now
        line = status_line(report)
        pad = max(self._width - len(line), 0)
        self._width = len(line)
        self.stream.write("\r" + line + " " * pad)
        self.stream.flush()

    def close(self) -> None:
        if self._width:
            self.stream.write("\n")
            self.stream.flush()
