"""Auditory features as objects, in the manner of ViSP's vpBasicFeature, without mutable state.

A feature knows its value from a measurement, its error against its desired value, its
interaction row (exact at the true source, approximated at an estimate: eqs. 16-17 and
35-36), its own degeneracy check, and how to learn its desired value at the desired pose.
A :class:`~auralservo.core.servo.Task` stacks features; the servo computes the law over
any stack, with nothing feature-specific in it. A new feature is one new class that
follows :class:`Feature`.

Features here:

- :class:`ILDFeature`, the paper's s = rho, e = rho - rho* (eqs. 10, 17);
- :class:`LogILDFeature`, s = ln rho, e = ln rho - ln rho*: mirror-symmetric;
- :class:`EnergyFeature`, s = E_M / E*, e = E_M / E* - 1 (eqs. 30, 36, normalised);
- :class:`ITDFeature`, s = tau in milliseconds (GCC-PHAT), e = tau - tau*.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, ClassVar, NamedTuple, Protocol, runtime_checkable

import numpy as np

from .checks import positive
from .interaction import ITD_UNIT, Row, energy_row, ild_row, itd_row, log_ild_row

__all__ = [
    "EnergyInputError",
    "Measurement",
    "Feature",
    "ILDFeature",
    "LogILDFeature",
    "EnergyFeature",
    "ITDFeature",
    "ILD_FEATURES",
    "RHO_LIMITS",
    "check_energy",
]

#: rho is clipped into this range: beyond it one channel is, for control, silent.
RHO_LIMITS = (1e-12, 1e12)
_NORMALISED_ENERGY_MAX = 1e12


class EnergyInputError(ValueError):
    """An energy that no microphone can measure: negative, NaN, infinite or not a number."""


def check_energy(name: str, value: Any) -> float:
    """Return ``value`` as a float, or raise :class:`EnergyInputError` saying why not.

    Booleans, strings, bytes and complex numbers are not energies.
    """
    if type(value) is float:  # the hot path: a plain float from frame_energies
        if value >= 0.0 and value != math.inf:
            return value
        if value != value:
            raise EnergyInputError(f"{name} energy must be finite, got {value}")
    if isinstance(value, bool | np.bool_ | str | bytes | complex | np.complexfloating):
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
    """Energies of the left and right microphones for one window, and its ITD.

    ``itd`` is the interaural time difference in seconds, the delay of the left microphone
    behind the right one (see :func:`~auralservo.core.interaction.itd_from_geometry`);
    NaN when it was not measured.
    """

    e_left: float
    e_right: float
    itd: float = math.nan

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


@runtime_checkable
class Feature(Protocol):
    """What the servo needs of a feature.

    ``name`` labels the feature in results and logs. ``key`` names its desired value in
    :meth:`Servo.set_desired` (``"rho"`` for both ILD features, so a user always gives
    rho*, whatever the feature's own units). ``desired`` is that value (None until taught);
    ``desired_value`` is s* in the feature's own units.
    """

    name: ClassVar[str]
    key: ClassVar[str]

    @property
    def desired(self) -> float | None: ...

    @property
    def desired_value(self) -> float: ...

    def value(self, m: Measurement) -> float: ...

    def error(self, value: float) -> float: ...

    def interaction(self, value: float, x: float, y: float, spacing: float) -> Row: ...

    def degenerate(self, x: float, y: float, spacing: float) -> bool: ...

    def learn(self, m: Measurement) -> float: ...

    def with_desired(self, desired: float) -> Feature: ...


@dataclass(frozen=True)
class _ScalarFeature:
    """Shared parts: e = s - s*, a copy with a new desired value, a positive desired value."""

    desired: float | None = 1.0
    #: Whether the desired value may be unknown (None) until the servo is taught.
    untaught_allowed: ClassVar[bool] = False

    def __post_init__(self) -> None:
        if self.desired is None and not self.untaught_allowed:
            raise ValueError(f"desired {self.key} must be given")  # type: ignore[attr-defined]
        if self.desired is not None:
            object.__setattr__(
                self, "desired", positive(f"desired {self.key}", self.desired)  # type: ignore[attr-defined]
            )

    def error(self, value: float) -> float:
        return value - self.desired_value  # type: ignore[attr-defined]

    def with_desired(self, desired: float) -> Any:
        return dataclasses.replace(self, desired=desired)


def _m1_distance_sq(x: float, y: float, spacing: float) -> float:
    """l1^2 = l^2 + d^2/4 - d x: the denominator of eqs. (16)-(17), the distance to M1."""
    return x * x + y * y + 0.25 * spacing * spacing - spacing * x


@dataclass(frozen=True)
class ILDFeature(_ScalarFeature):
    """The paper's ILD: s = rho = E_right / E_left, e = rho - rho*; row of eq. (16) / (17).

    Its error lives in (-rho*, inf), and the paper's gain reads ||e||_inf: the same angle
    gives very different commands on the two sides (see :class:`LogILDFeature`).
    """

    name: ClassVar[str] = "rho"
    key: ClassVar[str] = "rho"

    @property
    def desired_value(self) -> float:
        return self.desired  # type: ignore[return-value]

    def value(self, m: Measurement) -> float:
        return m.rho

    def interaction(self, value: float, x: float, y: float, spacing: float) -> Row:
        return ild_row(value, x, y, spacing)

    def degenerate(self, x: float, y: float, spacing: float) -> bool:
        return not _m1_distance_sq(x, y, spacing) > 0.0

    def learn(self, m: Measurement) -> float:
        return m.rho


@dataclass(frozen=True)
class LogILDFeature(_ScalarFeature):
    """The log-ILD: s = ln rho = ln l2^2 - ln l1^2, e = ln rho - ln rho*.

    Its row is derived for ln rho itself (:func:`~auralservo.core.interaction.log_ild_row`),
    so a source at the mirrored pose gives the mirrored command: e changes sign, the gain
    (which reads |e|) does not, and the row mirrors exactly. ``desired`` is rho*, as for
    :class:`ILDFeature`.
    """

    name: ClassVar[str] = "log_rho"
    key: ClassVar[str] = "rho"

    @property
    def desired_value(self) -> float:
        return math.log(self.desired)  # type: ignore[arg-type]

    def value(self, m: Measurement) -> float:
        return math.log(m.rho)

    def interaction(self, value: float, x: float, y: float, spacing: float) -> Row:
        return log_ild_row(x, y, spacing)

    def degenerate(self, x: float, y: float, spacing: float) -> bool:
        half = 0.5 * spacing
        l2_sq = (x + half) ** 2 + y * y
        return not (_m1_distance_sq(x, y, spacing) > 0.0 and l2_sq > 0.0)

    def learn(self, m: Measurement) -> float:
        return m.rho


@dataclass(frozen=True)
class EnergyFeature(_ScalarFeature):
    """s = E_M / E*, e = E_M / E* - 1; row of L_E-hat (eq. 36) scaled by 1 / E*.

    Normalising by the desired energy makes the feature, its error and so the gain free
    of the arbitrary energy units (DESIGN.md, "Energy scale"). ``desired`` is E*, None
    until taught.
    """

    desired: float | None = None
    name: ClassVar[str] = "energy"
    key: ClassVar[str] = "energy"
    untaught_allowed: ClassVar[bool] = True

    @property
    def desired_value(self) -> float:
        return 1.0

    def value(self, m: Measurement) -> float:
        return min(m.mean_energy / self.desired, _NORMALISED_ENERGY_MAX)  # type: ignore[operator]

    def interaction(self, value: float, x: float, y: float, spacing: float) -> Row:
        return energy_row(value, x, y)

    def degenerate(self, x: float, y: float, spacing: float) -> bool:
        return not x * x + y * y > 0.0

    def learn(self, m: Measurement) -> float:
        return m.mean_energy


@dataclass(frozen=True)
class ITDFeature:
    """The interaural time difference: s = tau / 1 ms, e = s - s*; row of :func:`itd_row`.

    tau > 0 puts the source on the right (M1), as rho > 1 does. Measured in milliseconds,
    its error is of order one, like the other features' errors, so the gain that reads
    ||e||_inf weighs it alike. ``desired`` is tau* in seconds; the default, 0, is the
    source straight ahead, and :meth:`learn` keeps it there (as the paper sets rho* = 1).
    A window without a valid ITD gives the value NaN; the servo then stops for that step.
    """

    desired: float | None = 0.0
    name: ClassVar[str] = "itd"
    key: ClassVar[str] = "itd"

    def __post_init__(self) -> None:
        if self.desired is None or not math.isfinite(self.desired):
            raise ValueError(f"desired itd must be a finite number of seconds, got {self.desired}")
        if abs(self.desired) > 0.01:
            raise ValueError(f"desired itd must be in seconds (|itd| <= 0.01), got {self.desired}")
        object.__setattr__(self, "desired", float(self.desired))

    @property
    def desired_value(self) -> float:
        return self.desired / ITD_UNIT  # type: ignore[operator]

    def value(self, m: Measurement) -> float:
        return m.itd / ITD_UNIT

    def error(self, value: float) -> float:
        return value - self.desired_value

    def interaction(self, value: float, x: float, y: float, spacing: float) -> Row:
        return itd_row(x, y, spacing)

    def degenerate(self, x: float, y: float, spacing: float) -> bool:
        half = 0.5 * spacing
        return not ((x - half) ** 2 + y * y > 0.0 and (x + half) ** 2 + y * y > 0.0)

    def learn(self, m: Measurement) -> float:
        return 0.0

    def with_desired(self, desired: float) -> ITDFeature:
        return dataclasses.replace(self, desired=desired)


#: The ILD features by the name of the servo's ``ild`` option.
ILD_FEATURES: dict[str, type] = {"ratio": ILDFeature, "log": LogILDFeature}
