"""Auditory features of the task: the ILD rho (eq. 10) and the normalised mean energy (eq. 30).

Each feature knows its value from a measurement, its error, and its (approximated)
interaction row, in the manner of ViSP's vpBasicFeature, without mutable state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .checks import positive
from .estimates import SourceEstimate
from .interaction import Row, energy_row, ild_row

__all__ = [
    "EnergyInputError",
    "Measurement",
    "ILDFeature",
    "EnergyFeature",
    "RHO_LIMITS",
    "check_energy",
]

#: rho is clipped into this range: beyond it one channel is, for control, silent.
RHO_LIMITS = (1e-12, 1e12)
_NORMALISED_ENERGY_MAX = 1e12


class EnergyInputError(ValueError):
    """An energy that no microphone can measure: negative, NaN, infinite or not a number."""


def check_energy(name: str, value: float) -> float:
    """Return ``value`` as a float, or raise :class:`EnergyInputError` saying why not."""
    if isinstance(value, complex | np.complexfloating):
        raise EnergyInputError(f"{name} energy must be a real number, got {value!r}")
    try:
        value = float(value)
    except OverflowError:
        raise EnergyInputError(f"{name} energy must be finite, got a number too large") from None
    except (TypeError, ValueError):
        raise EnergyInputError(f"{name} energy must be a real number, got {value!r}") from None
    if not math.isfinite(value):
        raise EnergyInputError(f"{name} energy must be finite, got {value}")
    if value < 0:
        raise EnergyInputError(f"{name} energy must be >= 0, got {value}")
    return value


class Measurement(NamedTuple):
    """Energies of the left and right microphones for one window."""

    e_left: float
    e_right: float

    @property
    def rho(self) -> float:
        """rho = E1 / E2 = E_right / E_left (eq. 10; M1 is the right microphone), clipped."""
        lo, hi = RHO_LIMITS
        if self.e_left <= 0:
            return hi if self.e_right > 0 else 1.0
        return min(max(self.e_right / self.e_left, lo), hi)

    @property
    def mean_energy(self) -> float:
        """E_M = (E1 + E2) / 2, eq. (30), without overflow for huge energies."""
        return 0.5 * self.e_left + 0.5 * self.e_right


@dataclass(frozen=True)
class ILDFeature:
    """s = rho, e = rho - rho*; row of L_rho-hat from eq. (17)."""

    desired: float = 1.0
    name = "rho"

    def __post_init__(self) -> None:
        object.__setattr__(self, "desired", positive("desired rho", self.desired))

    @property
    def desired_value(self) -> float:
        return self.desired

    def value(self, m: Measurement) -> float:
        return m.rho

    def error(self, value: float) -> float:
        return value - self.desired

    def interaction(self, value: float, estimate: SourceEstimate, spacing: float) -> Row:
        return ild_row(value, estimate.x, estimate.y, spacing)


@dataclass(frozen=True)
class EnergyFeature:
    """s = E_M / E*, e = E_M / E* - 1; row of L_E-hat (eq. 36) scaled by 1 / E*.

    Normalising by the desired energy makes the feature, its error and so the gain free
    of the arbitrary energy units (DESIGN.md, "Energy scale").
    """

    desired: float
    name = "energy"

    def __post_init__(self) -> None:
        object.__setattr__(self, "desired", positive("desired energy", self.desired))

    @property
    def desired_value(self) -> float:
        return 1.0

    def value(self, m: Measurement) -> float:
        return min(m.mean_energy / self.desired, _NORMALISED_ENERGY_MAX)

    def error(self, value: float) -> float:
        return value - 1.0

    def interaction(self, value: float, estimate: SourceEstimate, spacing: float) -> Row:
        return energy_row(value, estimate.x, estimate.y)
