"""The ambient noise floor of each channel, learned from the windows judged silent.

The window energy of a channel is E = S + N: the source's part S and the ambient noise N
(the noise of the zone, plus the microphones' own). E* is taught with the teaching
place's N inside it; in a noisier zone the same E* is reached farther from the source
and the ILD E_right / E_left is pulled towards 1. Subtracting N from both channels
before the features (eqs. 10 and 30 then read S alone) removes both effects.

N can only be measured while the source is silent: a continuous source adds S to every
window. :class:`NoiseFloor` therefore averages the windows that an activity detector
(:mod:`auralservo.sensing.activity`) judges silent, exponentially with time constant
``tau`` seconds, and keeps its value through activity. Its state is plain data (compared,
copied, pickled).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["NoiseFloor"]


@dataclass
class NoiseFloor:
    """Per-channel floor (N_left, N_right), None until a silent window was heard."""

    left: float | None = None
    right: float | None = None
    windows: int = 0  # silent windows averaged so far

    def reset(self) -> None:
        self.left = self.right = None
        self.windows = 0

    def restart(self) -> None:
        """Keep the value, but let the next silent window replace it and average afresh
        (the floor of the teaching place, used until the run hears its own silence)."""
        self.windows = 0

    @property
    def known(self) -> bool:
        return self.left is not None

    def learn(self, left: float, right: float, weight: float) -> None:
        """Average in one silent window: the first ones equally, later ones by ``weight``
        (dt / tau), so a floor that changes (a noisier zone) is followed."""
        if not (math.isfinite(left) and math.isfinite(right)):
            return
        self.windows += 1
        if self.left is None or self.right is None:
            self.left, self.right = left, right
            return
        a = max(weight, 1.0 / self.windows)
        self.left += a * (left - self.left)
        self.right += a * (right - self.right)

    def subtract(self, left: float, right: float, keep: float) -> tuple[float, float]:
        """The energies less the floor, each kept at least ``keep`` of itself (so a window
        barely above the floor, or below it by chance, stays positive and finite)."""
        if self.left is None or self.right is None:
            return left, right
        return max(left - self.left, keep * left), max(right - self.right, keep * right)
