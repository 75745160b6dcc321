"""Distance from the sound energy against the energy taught at a known distance."""

from __future__ import annotations

import math

__all__ = ["range_from_energy"]


def range_from_energy(energy: float, taught_energy: float, taught_distance: float) -> float:
    """l = l* sqrt(E* / E): inverse-square spreading from the energy E* heard at l*.

    In a room the reverberant field adds energy that does not fall with distance, so far
    sources are ranged short; the estimate is exact at the taught distance. NaN for
    non-positive energies.
    """
    if not (taught_energy > 0 and math.isfinite(taught_energy)):
        raise ValueError(f"taught_energy must be finite and > 0, got {taught_energy}")
    if not (taught_distance > 0 and math.isfinite(taught_distance)):
        raise ValueError(f"taught_distance must be finite and > 0, got {taught_distance}")
    if not (energy > 0 and math.isfinite(energy)):
        return math.nan
    return taught_distance * math.sqrt(taught_energy / energy)
