"""Keeping the interpreter out of the live loop's way while it runs.

Two things delay the loop in CPython, measured on a 2-core machine:

- **The GIL hand-over.** When the audio callback's thread (or the ROS executor's) keeps
  re-taking the GIL, the loop's thread waits up to the switch interval (5 ms by default)
  for it after a block has arrived: this was most of the 99th percentile of the latency.
  :class:`HotLoop` lowers the interval to ``switch_interval`` while the loop runs.
- **The garbage collector**, which runs at any allocation, on the command's path too.
  :class:`HotLoop` freezes what start-up allocated (``gc.freeze``) and turns automatic
  collection off; :meth:`HotLoop.safe_point`, called right after a command is out, collects
  the young generation, and everything now and then.

Both are process-wide settings; :meth:`HotLoop.stop` puts them back.
"""

from __future__ import annotations

import gc
import sys

__all__ = ["HotLoop"]


class HotLoop:
    """Interpreter settings for a real-time loop (see the module docstring).

    ``full_every``: safe points between collections of every generation.
    """

    def __init__(self, switch_interval: float = 0.0005, full_every: int = 600) -> None:
        if not switch_interval > 0:
            raise ValueError(f"switch_interval must be > 0 s, got {switch_interval}")
        self.switch_interval = float(switch_interval)
        self.full_every = int(full_every)
        self._saved: tuple[float, bool] | None = None
        self._count = 0

    @property
    def active(self) -> bool:
        return self._saved is not None

    def start(self) -> None:
        """After start-up: freeze what exists, stop automatic collection, shorten the
        switch interval."""
        if self._saved is not None:
            return
        self._saved = (sys.getswitchinterval(), gc.isenabled())
        gc.collect()
        gc.freeze()
        gc.disable()
        sys.setswitchinterval(self.switch_interval)

    def safe_point(self) -> None:
        """Collect at a moment when nothing is due (right after a publish)."""
        if self._saved is None:
            return
        self._count += 1
        if self._count % self.full_every == 0:
            gc.collect()
        elif self._count % 10 == 0:
            gc.collect(1)
        else:
            gc.collect(0)

    def stop(self) -> None:
        if self._saved is None:
            return
        interval, enabled = self._saved
        self._saved = None
        sys.setswitchinterval(interval)
        gc.unfreeze()
        if enabled:
            gc.enable()
