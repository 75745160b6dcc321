"""Broadband source directivity patterns.

A pattern gives the *amplitude* gain of a source as a function of the cosine
of the angle between the source's facing direction and the emission
direction (1 on axis, values in [0, 1]).  Energies scale with ``gain**2``: a
directional source scales the direct term of the energy model by
``D(theta)**2`` while the reverberant term hardly moves (DESIGN.md section 5).
That is why the paper's admissible poses with its directional loudspeaker
were "shaped by the sound radiation property of the speaker" (Sec. VI-B)
rather than circular as in Fig. 4.

The directivity factor ``Q = 4 pi / integral(gain**2 dOmega)`` (1 for an omni)
enters the critical distance ``r_c = 0.057 sqrt(Q V / RT60)``.

:func:`emission_gain` evaluates a pattern for many sources (e.g. image
sources with mirrored facing directions) and many receivers at once, pure
NumPy with broadcasting.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..core.kinds import build_kind

__all__ = [
    "Directivity",
    "Omnidirectional",
    "Cardioid",
    "Loudspeaker",
    "heading_vector",
    "emission_gain",
    "critical_distance",
    "DIRECTIVITY_KINDS",
    "make_directivity",
]


class Directivity(ABC):
    """A broadband amplitude directivity pattern, axisymmetric about the facing axis."""

    @abstractmethod
    def gain(self, cos_angle: ArrayLike) -> np.ndarray:
        """Amplitude gain in [0, 1] for ``cos(angle off axis)``; 1 on axis. Vectorised."""

    @property
    @abstractmethod
    def directivity_factor(self) -> float:
        """Directivity factor Q = 1 / mean(gain**2 over the sphere); 1 for an omni."""

    def power_gain(self, cos_angle: ArrayLike) -> np.ndarray:
        """Energy gain ``gain(cos_angle)**2``."""
        return self.gain(cos_angle) ** 2


def _cos(cos_angle: ArrayLike) -> np.ndarray:
    c = np.asarray(cos_angle, dtype=np.float64)
    if not np.all(np.isfinite(c)):
        raise ValueError("cos_angle must be finite")
    return np.clip(c, -1.0, 1.0)


@dataclass(frozen=True)
class Omnidirectional(Directivity):
    """Gain 1 in every direction; Q = 1."""

    def gain(self, cos_angle: ArrayLike) -> np.ndarray:
        """Return ones shaped like ``cos_angle``."""
        return np.ones_like(_cos(cos_angle))

    @property
    def directivity_factor(self) -> float:
        """Q = 1."""
        return 1.0


@dataclass(frozen=True)
class Cardioid(Directivity):
    """First-order pattern ``gain = |p + (1 - p) cos(angle)|``.

    ``p = 1`` is omnidirectional, ``0.5`` a cardioid (null at the rear),
    ``0.25`` a hypercardioid, ``0`` a figure of eight.  For ``p < 0.5`` the
    rear lobe has inverted polarity; taking the magnitude keeps the gain in
    [0, 1] and leaves the energy pattern ``gain**2`` unchanged.

    ``Q = 1 / (p**2 + (1 - p)**2 / 3)``, exact (the sphere mean of
    ``(p + (1-p) u)**2`` over ``u = cos`` uniform on [-1, 1]); 3 for the
    cardioid, 4 for the hypercardioid.
    """

    p: float = 0.5

    def __post_init__(self) -> None:
        if isinstance(self.p, bool) or not isinstance(self.p, int | float | np.number):
            raise ValueError(f"p must be a number in [0, 1], got {self.p!r}")
        if not (math.isfinite(self.p) and 0.0 <= self.p <= 1.0):
            raise ValueError(f"p must be in [0, 1], got {self.p!r}")

    def gain(self, cos_angle: ArrayLike) -> np.ndarray:
        """Return ``|p + (1 - p) cos_angle|``."""
        return np.abs(self.p + (1.0 - self.p) * _cos(cos_angle))

    @property
    def directivity_factor(self) -> float:
        """Q = 1 / (p^2 + (1 - p)^2 / 3)."""
        return 1.0 / (self.p**2 + (1.0 - self.p) ** 2 / 3.0)


@dataclass(frozen=True)
class Loudspeaker(Cardioid):
    """Broadband preset for a small box loudspeaker (the paper's source, Sec. VI-B).

    A subcardioid, ``p = 0.6``: -4.4 dB at 90 degrees, -14 dB at the rear,
    Q ~ 2.4.  Real loudspeakers are near omni at low frequencies and beam at
    high ones; this is a broadband average for white noise.
    """

    p: float = 0.6


def heading_vector(heading: ArrayLike, dim: int = 3) -> np.ndarray:
    """Unit vectors ``(cos h, sin h[, 0])`` for horizontal headings (rad, CCW from +x).

    Returns shape ``heading.shape + (dim,)``; ``dim`` is 2 or 3.
    """
    if dim not in (2, 3):
        raise ValueError(f"dim must be 2 or 3, got {dim}")
    h = np.asarray(heading, dtype=np.float64)
    if not np.all(np.isfinite(h)):
        raise ValueError("heading must be finite")
    parts = [np.cos(h), np.sin(h)]
    if dim == 3:
        parts.append(np.zeros_like(h))
    return np.stack(parts, axis=-1)


def _positions(x: ArrayLike, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim == 0 or a.shape[-1] not in (2, 3):
        raise ValueError(f"{name} must have a last dimension of 2 or 3, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite")
    return a


def emission_gain(
    directivity: Directivity,
    source_position: ArrayLike,
    facing: ArrayLike,
    target_positions: ArrayLike,
) -> np.ndarray:
    """Amplitude gains of a directional source towards target points.

    Parameters
    ----------
    directivity
        The pattern.
    source_position
        ``(..., D)`` with ``D`` = 2 or 3; one source or many (image sources).
    facing
        Either a scalar heading angle (rad, CCW from world +x, horizontal
        plane), or facing vectors ``(..., D)`` (normalised here; need not be
        unit).  A 2-D facing vector with 3-D positions gets ``z = 0``.  For
        arrays of headings, pass ``heading_vector(headings, D)``.
    target_positions
        ``(..., D)`` receiver points.

    All leading dimensions broadcast with NumPy rules; e.g. sources
    ``(M, 1, 3)``, facings ``(M, 1, 3)`` and targets ``(N, 3)`` give ``(M, N)``.
    A target that coincides with the source gets the on-axis gain 1.
    """
    src = _positions(source_position, "source_position")
    tgt = _positions(target_positions, "target_positions")
    dim = src.shape[-1]
    if tgt.shape[-1] != dim:
        raise ValueError(
            f"source_position and target_positions dimensions differ: {dim} vs {tgt.shape[-1]}"
        )
    fac = np.asarray(facing, dtype=np.float64)
    if fac.ndim == 0:
        fac = heading_vector(fac, dim)
    else:
        if not np.all(np.isfinite(fac)):
            raise ValueError("facing must be finite")
        if fac.shape[-1] == 2 and dim == 3:
            fac = np.concatenate([fac, np.zeros(fac.shape[:-1] + (1,))], axis=-1)
        if fac.shape[-1] != dim:
            raise ValueError(
                f"facing vectors must have last dimension {dim} (or be a scalar heading), "
                f"got shape {fac.shape}"
            )
        norm = np.linalg.norm(fac, axis=-1, keepdims=True)
        if np.any(norm == 0):
            raise ValueError("facing vectors must be non-zero")
        fac = fac / norm
    diff = tgt - src
    dist = np.linalg.norm(diff, axis=-1)
    dot = np.sum(diff * fac, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        cos = np.where(dist > 0, dot / np.where(dist > 0, dist, 1.0), 1.0)
    return directivity.gain(cos)


def critical_distance(volume: float, rt60: float, q: float = 1.0) -> float:
    """Critical distance ``r_c = 0.057 sqrt(Q V / RT60)`` in metres (Sabine)."""
    for name, v in (("volume", volume), ("rt60", rt60), ("q", q)):
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be finite and > 0, got {v!r}")
    return 0.057 * math.sqrt(q * volume / rt60)


DIRECTIVITY_KINDS: dict[str, type[Directivity]] = {
    "omni": Omnidirectional,
    "cardioid": Cardioid,
    "loudspeaker": Loudspeaker,
}


def make_directivity(kind: str, **params: Any) -> Directivity:
    """Build a pattern by name: ``omni``, ``cardioid`` (``p``), ``loudspeaker`` (``p``).

    Unknown kinds or parameters raise ValueError listing the valid ones.
    """
    return build_kind(DIRECTIVITY_KINDS, "directivity", kind, params)
