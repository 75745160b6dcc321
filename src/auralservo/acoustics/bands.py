"""Octave bands: pyroomacoustics' band split, the source's band powers, band coefficients.

The optional octave-band mode of the energy engine (``bands="octave"``) simulates each of
pyroomacoustics' octave bands (125 Hz ... 16 kHz at 48 kHz) with that band's wall
absorption and air absorption and sums the bands weighted by the source's own band
powers (DESIGN.md section 5); the signal engine's (:mod:`.band_rirs`) filters each band's
RIR by pyroomacoustics' octave filter bank instead.  Here:

* :func:`band_centers` and :func:`band_air_coefficients` (energy attenuation ``m_b`` in
  1/m: a path of ``r`` m keeps ``exp(-m_b r)`` of band ``b``'s energy), pyroomacoustics'
  air model at its default temperature and humidity;
* :func:`material_band_absorption`: a material's energy absorption per band, resampled
  to the bands by pyroomacoustics (``Material.resample``);
* :func:`spectrum_band_powers` splits a power spectrum at the octave bands' edges
  (``f_c / sqrt 2``; the lowest band takes what lies below it, the highest what lies
  above);
* :func:`signal_band_powers` measures a source signal's spectrum (white, pink,
  speech-shaped, a WAV...) by Welch's method on a few seconds drawn with a fixed seed.
"""

from __future__ import annotations

import functools

import numpy as np
import pyroomacoustics as pra
from scipy.signal import welch

from ..core.paper import SAMPLE_RATE
from ..rng import as_rng
from .decay import _air_bands

__all__ = [
    "BAND_MODES",
    "band_centers",
    "band_air_coefficients",
    "material_band_absorption",
    "spectrum_band_powers",
    "signal_band_powers",
    "signal_spectrum",
    "band_coherence_table",
    "COHERENCE_CYCLES",
]

#: The values of the scenario key ``environment.bands``.
BAND_MODES = ("broadband", "octave")
_N_RESPONSE = 8193  # frequencies (0 to fs/2) of the filter bank's responses


def band_centers(fs: int = SAMPLE_RATE) -> np.ndarray:
    """Centre frequencies (Hz) of pyroomacoustics' octave bands at ``fs``."""
    return np.asarray(_air_bands(int(fs))[1].centers, dtype=np.float64)


def band_air_coefficients(fs: int = SAMPLE_RATE) -> np.ndarray:
    """Air energy attenuation per band (1/m), pyroomacoustics' model."""
    return _air_bands(int(fs))[0].copy()


@functools.lru_cache(maxsize=64)
def material_band_absorption(value: float | str, fs: int = SAMPLE_RATE) -> tuple[float, ...]:
    """Energy absorption per octave band of one wall: a float (flat) or a material name."""
    n = band_centers(fs).size
    if isinstance(value, str):
        mat = pra.Material(value)
        mat.resample(_air_bands(int(fs))[1])
        coeffs = np.asarray(mat.energy_absorption["coeffs"], dtype=np.float64)
        if coeffs.size != n:  # pragma: no cover - pyroomacoustics always resamples to n
            raise ValueError(f"material {value!r}: {coeffs.size} bands, expected {n}")
        return tuple(float(v) for v in np.clip(coeffs, 0.0, 1.0))
    return (float(value),) * n


@functools.lru_cache(maxsize=8)
def _band_shares(fs: int) -> tuple[np.ndarray, np.ndarray]:
    """``(freqs, shares (n_freqs, n_bands))``: each frequency's band (one-hot)."""
    bank = _air_bands(int(fs))[1]
    edges = np.asarray(bank.bands, dtype=np.float64)[:, 0].copy()  # lower edges
    edges[0] = 0.0  # the lowest band keeps what lies below it, the highest what lies above
    grid = np.linspace(0.0, fs / 2.0, _N_RESPONSE)
    band = np.searchsorted(edges, grid, side="right") - 1
    shares = np.zeros((grid.size, edges.size))
    shares[np.arange(grid.size), band] = 1.0
    return grid, shares


def spectrum_band_powers(
    freqs: np.ndarray, psd: np.ndarray, fs: int = SAMPLE_RATE
) -> np.ndarray:
    """Shares ``(n_bands,)`` (sum 1) of a power spectrum ``psd`` sampled at ``freqs`` Hz."""
    f = np.asarray(freqs, dtype=np.float64)
    p = np.asarray(psd, dtype=np.float64)
    if f.ndim != 1 or f.shape != p.shape or f.size < 2:
        raise ValueError("freqs and psd must be 1-D arrays of the same length (>= 2)")
    if not (np.all(np.isfinite(p)) and np.all(p >= 0) and p.sum() > 0):
        raise ValueError("psd must be finite, >= 0 and not all zero")
    grid, shares = _band_shares(int(fs))
    s = np.interp(grid, f, p, left=0.0, right=0.0)
    powers = s @ shares
    return powers / powers.sum()


def signal_spectrum(
    signal, fs: int = SAMPLE_RATE, duration: float = 4.0, seed: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """``(freqs, psd)``: a source signal's measured power spectrum, ``duration`` seconds from
    ``signal.generate`` with ``seed``, Welch's method (4096-sample segments)."""
    if not hasattr(signal, "generate"):
        raise TypeError(f"signal must have a generate method, got {type(signal).__name__}")
    x = np.asarray(signal.generate(duration, int(fs), as_rng(seed)), dtype=np.float64)
    if x.ndim != 1 or not np.any(x):
        raise ValueError("signal: the generated samples are silent or not 1-D")
    return welch(x, fs=fs, nperseg=min(4096, x.size))


def signal_band_powers(
    signal, fs: int = SAMPLE_RATE, duration: float = 4.0, seed: int = 0
) -> np.ndarray:
    """Band shares ``(n_bands,)`` (sum 1) of a source signal's measured spectrum
    (:func:`signal_spectrum`)."""
    return spectrum_band_powers(*signal_spectrum(signal, fs, duration, seed), fs)


#: A band's coherence table spans this many reciprocal bandwidths (then a Hann taper).
COHERENCE_CYCLES = 6.0


def band_coherence_table(
    freqs: np.ndarray, psd: np.ndarray, band: int, fs: int = SAMPLE_RATE, step: float = 1 / 16
) -> np.ndarray:
    """Normalised autocorrelation ``rho_b(tau)`` of the source restricted to octave band
    ``band``, at lags ``0, step, ...`` samples: two images ``tau`` apart in that band add
    the cross energy ``2 a_i a_j rho_b(tau)``.  It spans :data:`COHERENCE_CYCLES` over the
    band's width (tapered to 0 over its second half): band-limited images stay coherent
    over ``1 / B``, 6 ms in the lowest band, far longer than the white kernel's 80 samples."""
    grid, shares = _band_shares(int(fs))
    s = np.interp(grid, np.asarray(freqs, float), np.asarray(psd, float), left=0.0, right=0.0)
    inside = shares[:, band] > 0
    f, s = grid[inside], s[inside]
    if s.sum() <= 0:  # the source has nothing in this band (its share is 0): flat
        s = np.ones_like(f)
    width = max(float(f[-1] - f[0]), 1.0)
    span = COHERENCE_CYCLES * fs / width  # samples
    tau = np.arange(0.0, span + 0.5 * step, step)
    rho = (np.cos(2.0 * np.pi * np.outer(tau / fs, f)) @ s) / s.sum()
    half = tau.size // 2
    taper = np.ones(tau.size)
    taper[half:] = 0.5 * (1.0 + np.cos(np.pi * np.arange(tau.size - half) / (tau.size - half)))
    return rho * taper
