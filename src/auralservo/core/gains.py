"""Gains of the control law: constant, and ViSP's three-parameter adaptive gain.

A gain maps a norm x to lambda(x). Which norm is the servo's choice (``gain_norm``): the
paper evaluates lambda on ||e||_inf, the infinity norm of the feature error (Sec. VI-A);
ViSP's vpServo evaluates it on ||J^+ e||_inf, the infinity norm of the unscaled velocity,
which mixes m/s and rad/s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

from .checks import positive
from .kinds import build_kind
from .paper import GAIN_AT_ZERO, GAIN_DECAY

__all__ = ["Gain", "ConstantGain", "AdaptiveGain", "paper_gain", "GAIN_KINDS", "make_gain"]


class Gain(Protocol):
    def __call__(self, error_norm: float) -> float: ...


@dataclass(frozen=True)
class ConstantGain:
    """lambda(x) = value."""

    value: float = 0.5

    def __post_init__(self) -> None:
        object.__setattr__(self, "value", positive("value", self.value))

    def __call__(self, error_norm: float) -> float:
        return self.value


@dataclass(frozen=True)
class AdaptiveGain:
    """ViSP's vpAdaptiveGain: lambda(x) = (l0 - linf) exp(-l0' x / (l0 - linf)) + linf.

    ``at_zero`` is l0 = lambda(0), ``at_infinity`` is linf, ``slope_at_zero`` is l0', the
    magnitude of lambda's slope at x = 0. It lowers the gain when x is large, which
    smooths motion, at the price of a lag when following a moving source.
    """

    at_zero: float = GAIN_AT_ZERO
    at_infinity: float = 0.0
    slope_at_zero: float = GAIN_AT_ZERO * GAIN_DECAY

    def __post_init__(self) -> None:
        object.__setattr__(self, "at_zero", positive("at_zero", self.at_zero))
        object.__setattr__(self, "at_infinity", positive("at_infinity", self.at_infinity, True))
        object.__setattr__(self, "slope_at_zero", positive("slope_at_zero", self.slope_at_zero))
        if self.at_infinity >= self.at_zero:
            raise ValueError(
                f"at_infinity ({self.at_infinity}) must be below at_zero ({self.at_zero})"
            )

    def __call__(self, error_norm: float) -> float:
        span = self.at_zero - self.at_infinity
        return span * math.exp(-self.slope_at_zero * error_norm / span) + self.at_infinity


def paper_gain() -> AdaptiveGain:
    """The paper's lambda(x) = 0.45 exp(-1.5 x) (Fig. 6): l0 = 0.45, linf = 0, l0' = 0.675."""
    return AdaptiveGain(
        at_zero=GAIN_AT_ZERO, at_infinity=0.0, slope_at_zero=GAIN_AT_ZERO * GAIN_DECAY
    )


#: Gains by kind name, as scenario files give them.
GAIN_KINDS: dict[str, type] = {"adaptive": AdaptiveGain, "constant": ConstantGain}


def make_gain(kind: str, **params: float) -> Gain:
    """A gain by kind name (see :data:`GAIN_KINDS`) and parameters."""
    return build_kind(GAIN_KINDS, "gain", kind, params)
