"""Estimated source parameters (x-hat, y-hat) for the approximated interaction matrices.

Two strategies of the paper (Sec. III-C): a fixed point on the louder side (Fig. 6), and
a point on the circle C of eq. (19) on which the ILD places the source.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple, Protocol

from .checks import positive, real
from .kinds import build_kind
from .paper import DEPTH_ESTIMATE, LATERAL_ESTIMATE

__all__ = [
    "SourceEstimate",
    "EstimateStrategy",
    "FixedEstimate",
    "CircleEstimate",
    "sign",
    "ESTIMATE_KINDS",
    "make_estimate",
]


def sign(value: float) -> float:
    """sign() with sign(0) = 0: rho = 1 gives x-hat = 0, the bisector of eq. (20).

    Works for Python and NumPy scalars alike, and returns a float.
    """
    return 1.0 if value > 0 else (-1.0 if value < 0 else 0.0)


class SourceEstimate(NamedTuple):
    """Estimated source position in F_m, used in place of (x_s, y_s) in eqs. (17) and (36)."""

    x: float
    y: float

    @property
    def distance_sq(self) -> float:
        return self.x * self.x + self.y * self.y


class EstimateStrategy(Protocol):
    def estimate(self, rho: float, spacing: float) -> SourceEstimate: ...


@dataclass(frozen=True)
class FixedEstimate:
    """x-hat = sign(rho - 1) * lateral, y-hat = depth: the paper's Fig. 6 (1 m and 1 m)."""

    depth: float = DEPTH_ESTIMATE
    lateral: float = LATERAL_ESTIMATE

    def __post_init__(self) -> None:
        object.__setattr__(self, "depth", positive("depth", self.depth))
        object.__setattr__(self, "lateral", positive("lateral", self.lateral, allow_zero=True))

    def estimate(self, rho: float, spacing: float) -> SourceEstimate:
        return SourceEstimate(sign(rho - 1.0) * self.lateral, self.depth)


@dataclass(frozen=True)
class CircleEstimate:
    """A point on the circle C of eq. (19), with y-hat in (0, c_r) and l-hat > d/2.

    y-hat is ``depth``, capped at ``max_fraction`` of the radius c_r. Of the two points of C
    at that y-hat, the one nearer the microphone axis is taken (it matches a source ahead
    of the robot); if it does not satisfy l-hat > d/2 (1 + margin), the far one is taken,
    which lies beyond the circle's centre c_x, |c_x| > d/2. For a very large ILD (rho or
    1/rho beyond about 1e3) C shrinks onto M1 and even that point sits at l-hat ~ d/2: the
    estimate stays finite and on the louder side, but J-hat is large and the command
    saturates.
    For rho = 1, C degenerates into the bisector (eq. 20): x-hat = 0, y-hat = depth.
    """

    depth: float = 1.0
    max_fraction: float = 0.9
    margin: float = 0.05

    def __post_init__(self) -> None:
        object.__setattr__(self, "depth", positive("depth", self.depth))
        fraction = real("max_fraction", self.max_fraction)
        if not (0 < fraction < 1):
            raise ValueError(f"max_fraction must lie in (0, 1), got {self.max_fraction}")
        object.__setattr__(self, "max_fraction", fraction)
        object.__setattr__(self, "margin", positive("margin", self.margin))

    def estimate(self, rho: float, spacing: float) -> SourceEstimate:
        d = spacing
        if rho == 1.0:
            return SourceEstimate(0.0, self.depth)
        # Eq. (19) in terms of rho = E1/E2: c_x = d/2 (rho+1)/(rho-1), c_r = d sqrt(rho)/|rho-1|.
        c_x = 0.5 * d * (rho + 1.0) / (rho - 1.0)
        c_r = d * math.sqrt(rho) / abs(rho - 1.0)
        if not (math.isfinite(c_x) and math.isfinite(c_r)):
            return SourceEstimate(0.0, self.depth)
        y = min(self.depth, self.max_fraction * c_r)
        half_chord = math.sqrt(max(c_r * c_r - y * y, 0.0))
        side = 1.0 if c_x > 0 else -1.0
        # Near root c_x - side * half_chord, written without cancellation (c_x^2 - c_r^2 = d^2/4).
        x = side * (0.25 * d * d + y * y) / (abs(c_x) + half_chord)
        if x * x + y * y <= (0.5 * d * (1.0 + self.margin)) ** 2:
            x = c_x + side * half_chord
        return SourceEstimate(x, y)


#: Estimate strategies by kind name, as scenario files give them.
ESTIMATE_KINDS: dict[str, type] = {"fixed": FixedEstimate, "circle": CircleEstimate}


def make_estimate(kind: str, **params: float) -> EstimateStrategy:
    """An estimate strategy by kind name (see :data:`ESTIMATE_KINDS`) and parameters."""
    return build_kind(ESTIMATE_KINDS, "estimate", kind, params)
