"""Compiled early-RIR builder of the signal engine (numba).

:func:`build_early` writes the same RIR as :meth:`.rir.RIRModel.build` (the NumPy
reference, paper eqs. 24-25 with pyroomacoustics' Hann-windowed sinc fractional delay):
each image adds ``amp * hann[k] * sinc(k - frac)`` at the taps ``floor(t) + k``,
``|k| <= 40``, ``t = dist fs / c + delay`` samples; taps past the early part are dropped.
The same operations in the same order, so the two agree to the last bits (the tests
compare them); it saves the NumPy path's temporary arrays at every control step.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .rir import _FDL2, _SIGNED_HANN, RIRModel

__all__ = ["build_early", "build_band_early"]


@njit(cache=True, nogil=True)
def _build(amp, dist, samples_per_metre, delay, n, signed_hann, half):  # pragma: no cover
    out = np.zeros((2, n))
    for m in range(2):
        for i in range(amp.shape[1]):
            t = dist[m, i] * samples_per_metre + delay
            ip = math.floor(t)
            frac = min(max(t - ip, 1e-9), 1.0 - 1e-9)
            scale = amp[m, i] * (math.sin(math.pi * frac) / math.pi)
            for j in range(2 * half + 1):
                idx = ip + j - half
                if idx < n:
                    out[m, idx] += (scale * signed_hann[j]) / ((j - half) - frac)
    return out


def build_early(model: RIRModel, amp: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """Early RIRs ``(2, model.n_early)`` from image amplitudes and distances ``(2, n)``,
    as ``model.build(amp, dist)``."""
    return _build(*_arguments(model, amp, dist))


def _arguments(model: RIRModel, amp: np.ndarray, dist: np.ndarray) -> tuple:
    """The compiled builders' arguments: amplitudes, distances, the model's constants."""
    return (
        np.ascontiguousarray(amp, dtype=np.float64),
        np.ascontiguousarray(dist, dtype=np.float64),
        model.fs / model.c,
        float(model.delay),
        int(model.n_early),
        _SIGNED_HANN,
        _FDL2,
    )


@njit(cache=True, nogil=True)
def _build_bands(amp, dist, samples_per_metre, delay, n, signed_hann, half):  # pragma: no cover
    n_bands = amp.shape[0]
    out = np.zeros((n_bands, 2, n))
    for m in range(2):
        for i in range(amp.shape[2]):
            t = dist[m, i] * samples_per_metre + delay
            ip = math.floor(t)
            frac = min(max(t - ip, 1e-9), 1.0 - 1e-9)
            unit = math.sin(math.pi * frac) / math.pi
            for j in range(2 * half + 1):
                idx = ip + j - half
                if idx < n:
                    v = unit * signed_hann[j] / ((j - half) - frac)
                    for b in range(n_bands):
                        out[b, m, idx] += amp[b, m, i] * v
    return out


def build_band_early(model: RIRModel, amp: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """One early RIR per band, ``(n_bands, 2, model.n_early)``, from per-band image
    amplitudes ``(n_bands, 2, n)`` and the images' distances ``(2, n)`` (same kernel as
    :func:`build_early`, the sinc evaluated once for every band)."""
    return _build_bands(*_arguments(model, amp, dist))
