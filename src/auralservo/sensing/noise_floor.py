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
copied, pickled). :class:`MinimumStatistics` finds the floor without a known silence:
the minimum of the smoothed energy over a sliding span (Martin 2001).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from statistics import NormalDist

__all__ = ["NoiseFloor", "MinimumStatistics", "min_shortfall"]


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


@dataclass
class MinimumStatistics:
    """The noise floor without a known silence: minimum statistics (R. Martin, 2001).

    Each channel's window energy is smoothed, P = a P + (1 - a) E with
    a = exp(-period / smoothing), and the floor is the minimum of P over the last
    ``span`` seconds, searched as Martin does in ``U`` sub-windows (the minimum of each
    finished sub-window is kept, the oldest dropped). A source that pauses at least once
    per span leaves its pauses at the minimum: the floor follows the ambient noise
    whether or not an activity detector heard a silence. A source that never pauses for
    a whole span is the minimum itself (energies alone cannot tell it from noise).

    The minimum of noisy values lies below their mean: with P's relative spread s and
    n effectively independent values in the span (n = D (1 - a) / (1 + a), D windows),
    E[min P] ~ N (1 + s z_n), z_n the expected minimum of n standard normal values
    (Blom's approximation, Phi^-1((1 - 0.375) / (n + 0.25))). ``bias`` divides the
    minimum by (1 + s z_n): Martin's bias compensation, here in its Gaussian form. s is
    learned from the windows near the floor: the squared difference of two consecutive
    such windows, relative to the floor, has mean 2 v (v the windows' relative variance),
    and s^2 = v (1 - a) / (1 + a).
    """

    smoothed: tuple[float, float] | None = None
    current: tuple[float, float] = (math.inf, math.inf)  # this sub-window's minimum
    count: int = 0  # windows in this sub-window
    minima: tuple[tuple[float, float], ...] = ()  # finished sub-windows, oldest first
    variance: float = 0.0  # v, relative variance of the windows near the floor
    previous: tuple[float, float] | None = None  # the last window's energies
    floor: tuple[float, float] | None = None  # the compensated minimum

    def reset(self) -> None:
        self.__init__()  # type: ignore[misc]

    def update(self, left: float, right: float, period: float, smoothing: float,
               span: float, bias: bool, sub_windows: int = 4) -> tuple[float, float] | None:
        """Take one window's energies; return the floor (N_left, N_right)."""
        if not (math.isfinite(left) and math.isfinite(right)) or left <= 0 or right <= 0:
            return self.floor
        a = math.exp(-period / smoothing)
        if self.smoothed is None:
            self.smoothed = (left, right)
        else:
            pl, pr = self.smoothed
            self.smoothed = (a * pl + (1 - a) * left, a * pr + (1 - a) * right)
        windows = max(1, int(round(span / period)))
        per = max(1, math.ceil(windows / sub_windows))
        cl, cr = self.current
        sl, sr = self.smoothed
        self.current = (min(cl, sl), min(cr, sr))
        self.count += 1
        found = self.current
        for ml, mr in self.minima:
            found = (min(found[0], ml), min(found[1], mr))
        if self.count >= per:  # the sub-window is done: keep its minimum
            self.minima = (*self.minima, self.current)[-(sub_windows - 1):] if (
                sub_windows > 1) else ()  # fmt: skip
            self.current, self.count = (math.inf, math.inf), 0
        if self.floor is not None and self.previous is not None:
            (nl, nr), (ql, qr) = self.floor, self.previous
            # both windows within 6 dB of the floor, in both channels: noise alone
            if max(left, ql) < 4.0 * nl and max(right, qr) < 4.0 * nr and nl > 0 and nr > 0:
                dl, dr = (left - ql) / nl, (right - qr) / nr
                self.variance += 0.05 * (0.25 * (dl * dl + dr * dr) - self.variance)
        self.previous = (left, right)
        factor = 1.0
        if bias:
            factor = 1.0 / (1.0 + min_shortfall(self.variance, a, windows))
        self.floor = (found[0] * factor, found[1] * factor)
        return self.floor


def min_shortfall(variance: float, a: float, windows: int) -> float:
    """s z_n: the expected minimum of the smoothed power over ``windows`` windows, relative
    to its mean, less 1 (:class:`MinimumStatistics`); at least -0.5."""
    if variance <= 0.0:
        return 0.0
    ratio = (1.0 - a) / (1.0 + a)
    n = max(1.0, windows * ratio)
    z = NormalDist().inv_cdf(0.625 / (n + 0.25)) if n > 1.0 else 0.0
    return max(-0.5, math.sqrt(variance * ratio) * z)
