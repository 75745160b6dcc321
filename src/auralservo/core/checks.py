"""Parameter checks shared by the configuration classes.

A real number here is an ``int``, a ``float`` or a NumPy real scalar. Booleans, strings,
bytes, complex numbers and anything else are errors that name the parameter, so that
``True`` never runs as a gain of 1.0 and ``"1.0"`` never runs as an energy.
"""

from __future__ import annotations

import math
import numbers
import operator
from typing import Any

import numpy as np

__all__ = ["real", "finite", "positive", "integer"]


def real(name: str, value: Any) -> float:
    """``value`` as a float, or a TypeError / ValueError that names ``name`` and says why.

    Infinities and NaN pass (see :func:`finite`); an int too large for a float does not.
    """
    if (
        isinstance(value, bool | np.bool_ | str | bytes)
        or not isinstance(value, numbers.Real | np.floating | np.integer)
    ):
        raise TypeError(f"{name} must be a real number, got {value!r}")
    try:
        return float(value)
    except OverflowError:
        raise ValueError(f"{name} must be finite, got a number too large for a float") from None


def finite(name: str, value: Any) -> float:
    """A finite real number, or an error naming ``name``."""
    value = real(name, value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value}")
    return value


def positive(name: str, value: Any, allow_zero: bool = False) -> float:
    """``value`` as a float, or an error: it must be finite and > 0 (>= 0 if allowed)."""
    value = real(name, value)
    ok = math.isfinite(value) and (value >= 0 if allow_zero else value > 0)
    if not ok:
        raise ValueError(f"{name} must be finite and {'>=' if allow_zero else '>'} 0, got {value}")
    return value


def integer(name: str, value: Any) -> int:
    """``value`` as a plain int (a Python or NumPy integer, not a bool or a float)."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Integral | np.integer):
        raise TypeError(f"{name} must be an integer, got {value!r}")
    return operator.index(value)
