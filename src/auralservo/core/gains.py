"""Gains of the control law: constant, and ViSP's three-parameter adaptive gain."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

from .checks import positive
from .kinds import build_kind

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
    magnitude of lambda's slope at x = 0. The error norm x is the infinity norm of e.
    """

    at_zero: float = 0.45
    at_infinity: float = 0.0
    slope_at_zero: float = 0.675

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
    return AdaptiveGain(at_zero=0.45, at_infinity=0.0, slope_at_zero=0.675)


#: Gains by kind name, as scenario files give them.
GAIN_KINDS: dict[str, type] = {"adaptive": AdaptiveGain, "constant": ConstantGain}


def make_gain(kind: str, **params: float) -> Gain:
    """A gain by kind name (see :data:`GAIN_KINDS`) and parameters."""
    return build_kind(GAIN_KINDS, "gain", kind, params)
