"""Parameter checks shared by the configuration classes."""

from __future__ import annotations

import math

__all__ = ["positive"]


def positive(name: str, value: float, allow_zero: bool = False) -> float:
    """``value`` as a float, or a ValueError: it must be finite and > 0 (>= 0 if allowed)."""
    value = float(value)
    ok = math.isfinite(value) and (value >= 0 if allow_zero else value > 0)
    if not ok:
        raise ValueError(f"{name} must be finite and {'>=' if allow_zero else '>'} 0, got {value}")
    return value
