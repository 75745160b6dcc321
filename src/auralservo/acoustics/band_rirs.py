"""Octave-band RIRs of the signal engine (``bands="octave"``), built as pyroomacoustics
builds its multi-band image-source RIRs.

pyroomacoustics builds, for every octave band, the RIR with that band's wall damping and
air attenuation, passes it through that band of its octave filter bank (a room's
``octave_bands``: an Antoni filter bank, zero-phase, whose bands sum to one) and sums
the bands.  :class:`BandRIRs` does the same per pose for one zone:

* per-band image amplitudes (paper eq. 24 per band): that band's damping (the image
  structure of ``RIRModel(band=b)``: the band's wall absorption) and air
  ``exp(-m_b r / 2)``, with the geometry and directivity of the broadband model;
* one early RIR per band (the compiled kernel of :mod:`._rir_kernel`), filtered by the
  band's response ``R_b(f)`` (the FFT of pyroomacoustics' own analysis of an impulse)
  and summed, in the frequency domain;
* the band filters are zero-phase, so the summed RIR starts :attr:`BandRIRs.lead`
  samples before the broadband one (the 125 Hz band's filter reaches about 12 ms both
  ways); the signal engine reads the signal that far ahead;
* the tail: each band's own tail (``RIRModel(band=b).tail_density``: the band's T30 and
  air), drawn from one diffuse noise shared by the bands (so that the bands add
  coherently at the crossovers, as their early parts do; independent noises would lose
  3 dB there), filtered by its band and summed once per episode.

Bands that hold less than :data:`.energy_engine.MIN_BAND_SHARE` of the source's power are
skipped, as in the energy engine's band mode; a skipped band's filter response is given to
the nearest simulated band, so that the responses still sum to one at every frequency
(the filters overlap: a 200 Hz sine, all in the 250 Hz band, also passes the 125 Hz
band's filter).
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

import numpy as np
import scipy.fft as sfft
from numpy.typing import ArrayLike

from ._rir_kernel import build_band_early
from .bands import band_air_coefficients
from .decay import _air_bands
from .directivity import Directivity, Omnidirectional
from .rir import RIRModel, near_walls, reflection_offsets

__all__ = ["BandRIRs", "band_responses", "band_lead", "merged_responses", "LEAD_ENERGY"]

#: The band filters are cut where less than this share of a band's energy lies beyond.
LEAD_ENERGY = 1e-4
_PROBE = 1 << 14  # length of the impulse that measures the bank's reach


@functools.lru_cache(maxsize=32)
def band_responses(fs: int, nfft: int) -> np.ndarray:
    """Zero-phase responses ``R_b`` of pyroomacoustics' octave filter bank on the rfft
    bins of length ``nfft``: ``(n_bands, nfft // 2 + 1)``, real, summing to 1 over the bands."""
    bank = _air_bands(int(fs))[1]
    impulse = np.zeros(nfft)
    impulse[nfft // 2] = 1.0
    out = np.asarray(bank.analysis(impulse), dtype=np.float64)  # (nfft, n_bands)
    irs = np.roll(out, -(nfft // 2), axis=0)  # lag k at k, lag -k at nfft - k
    return np.ascontiguousarray(sfft.rfft(irs, axis=0).real.T)


@functools.lru_cache(maxsize=8)
def band_lead(fs: int) -> int:
    """Reach (samples, each way) of the bank's filters: beyond it every band keeps less
    than :data:`LEAD_ENERGY` of its energy."""
    bank = _air_bands(int(fs))[1]
    impulse = np.zeros(_PROBE)
    impulse[_PROBE // 2] = 1.0
    irs = np.asarray(bank.analysis(impulse), dtype=np.float64).T  # (n_bands, _PROBE)
    lags = np.abs(np.arange(_PROBE) - _PROBE // 2)
    reach = 0
    for ir in irs:
        e = np.bincount(lags, weights=ir**2)  # energy per |lag|
        beyond = np.cumsum(e[::-1])[::-1]  # energy at |lag| >= k
        reach = max(reach, int(np.argmax(beyond < LEAD_ENERGY * e.sum())))
    return reach


def merged_responses(responses: np.ndarray, bands: Sequence[int]) -> np.ndarray:
    """``(len(bands), n_freqs)``: the responses of ``bands``, each skipped band's added to
    the nearest of ``bands`` (the lower one on a tie); the rows sum as all the bands do."""
    kept = list(bands)
    out = responses[kept].copy()
    for b in range(responses.shape[0]):
        if b not in kept:
            out[int(np.argmin([abs(k - b) for k in kept]))] += responses[b]
    return out


def _diffuse_noise(rng: np.random.Generator, n: int, fs: int, spacing: float, c: float):
    """Two unit-variance noises ``(2, n)`` with the diffuse coherence ``sinc(k d)`` (the
    Cholesky mixing per frequency bin of :meth:`.rir.RIRModel.tail`)."""
    nfft = n + (n % 2)
    spec = np.fft.rfft(rng.standard_normal((2, nfft)), axis=1)
    gamma = np.sinc(2.0 * np.fft.rfftfreq(nfft, 1.0 / fs) * spacing / c)
    mixed = np.empty_like(spec)
    mixed[0] = spec[0]
    mixed[1] = gamma * spec[0] + np.sqrt(np.maximum(1.0 - gamma**2, 0.0)) * spec[1]
    return np.fft.irfft(mixed, n=nfft, axis=1)[:, :n]


class BandRIRs:
    """One zone's octave-band early RIRs (per pose) and tail (per episode).

    ``model`` is the zone's broadband :class:`.rir.RIRModel` (geometry, directivity,
    order); ``bands`` the indices of the octave bands simulated; ``rng`` draws the tail.
    """

    def __init__(
        self,
        model: RIRModel,
        bands: Sequence[int],
        rng: np.random.Generator,
        tail: bool = True,
    ):
        if len(bands) == 0:
            raise ValueError("bands must name at least one octave band")
        self.model = model
        self.bands = tuple(int(b) for b in bands)
        room = model.room
        self.models = [
            RIRModel(room, fs=model.fs, max_order=model.max_order, tail=tail, c=model.c,
                     mic_spacing=model.mic_spacing, directivity=model.directivity,
                     min_distance=model.min_distance, band=b, rng=0)
            for b in self.bands
        ]  # fmt: skip
        ref = model.structure
        for m in self.models:
            st = m.structure
            same = np.array_equal(st.signs, ref.signs) and np.array_equal(st.offsets, ref.offsets)
            if not same:
                raise RuntimeError("octave bands' image structures differ in geometry")
        #: per band and image: the amplitude product of the wall reflections
        self.damping = np.stack([m.structure.damping for m in self.models])
        air = band_air_coefficients(model.fs)[list(self.bands)]
        self.air = air if model.air is not None else None
        self.lead = band_lead(model.fs)
        self.n_early = model.n_early + 2 * self.lead
        self.nfft = sfft.next_fast_len(self.n_early, real=True)
        self._responses = merged_responses(band_responses(model.fs, self.nfft), self.bands)
        self._rng = rng
        self._tail: np.ndarray | None = None

    # -- early part ---------------------------------------------------------------------
    def amplitudes(
        self, source_xyz: ArrayLike, facing: ArrayLike, mic_xyz: ArrayLike,
        directivity: Directivity | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
        """Image amplitudes per band ``(n_bands, 2, n)`` and path lengths ``(2, n)``, as
        ``RIRModel(band=b).early_amplitudes`` for each band (air exact, not tabulated)."""
        model = self.model
        src, fac, mics = model.check_pose(source_xyz, facing, mic_xyz)
        size = np.asarray(model.room.size, dtype=np.float64)
        img, extra = model.image_positions(src)
        diff = reflection_offsets(mics, img, size, near_walls(mics, size))
        dist = np.maximum(np.sqrt(np.einsum("mnk,mnk->mn", diff, diff)), model.min_distance)
        path = dist.copy()
        if extra > 0.0:
            path[:, 1:] += extra
        amp = self.damping[:, None, :] / path[None, :, :]
        if self.air is not None:
            amp *= np.exp(-0.5 * self.air[:, None, None] * path[None, :, :])
        d = directivity if directivity is not None else model.directivity
        if not isinstance(d, Omnidirectional):
            cos = np.einsum("mnk,nk->mn", diff, model.structure.signs * fac[None, :]) / dist
            amp *= d.gain(np.clip(cos, -1.0, 1.0))[None, :, :]
        return amp, path

    def build(self, amp: np.ndarray, dist: np.ndarray) -> np.ndarray:
        """The summed band RIRs ``(2, n_early + 2 lead)``; sample ``j`` is lag ``j - lead``."""
        per_band = build_band_early(self.model, amp, dist)  # (n_bands, 2, n_early)
        spectra = sfft.rfft(per_band, self.nfft, axis=2)
        summed = (self._responses[:, None, :] * spectra).sum(axis=0)
        return self._unwrap(sfft.irfft(summed, self.nfft, axis=1), self.model.n_early)

    def _unwrap(self, h: np.ndarray, n: int) -> np.ndarray:
        """Circular zero-phase output -> lags ``[-lead, n + lead)``."""
        lead = self.lead
        return np.concatenate([h[:, h.shape[1] - lead :], h[:, : n + lead]], axis=1)

    # -- tail ---------------------------------------------------------------------------
    def source_tail_factor(
        self, source_xyz: ArrayLike, mic_xyz: ArrayLike, shares: np.ndarray
    ) -> float:
        """The summed band tails' energy factor for a pose: each band's
        :meth:`.rir.RIRModel.source_tail_factor` (its own late-level fit), weighted by the
        tail energy that band carries for a source whose band power shares are ``shares``
        (indexed like :func:`.bands.band_centers`), as the energy engine's band mode sums
        them."""
        w = np.array([shares[b] * m.tail_energy_omni for b, m in zip(self.bands, self.models,
                                                                      strict=True)])  # fmt: skip
        total = float(w.sum())
        if not total > 0.0:
            return self.model.source_tail_factor(source_xyz, mic_xyz)
        f = [m.source_tail_factor(source_xyz, mic_xyz) for m in self.models]
        return float(np.dot(w, f)) / total

    @property
    def tail(self) -> np.ndarray:
        """The summed band tails for an omni source, ``(2, n_tail + 2 lead)`` (lag ``j -
        lead``).  Each band's tail, through its band filter, is renormalised per channel to
        the share of its analytic energy that a flat spectrum puts in that band (the
        realisation's own in-band energy would vary by tenths of a dB in the low bands,
        which have few degrees of freedom).  Drawn once from the rng."""
        if self._tail is None:
            self._tail = self._draw_tail()
        return self._tail

    @property
    def n_tail(self) -> int:
        return max(m.n_tail for m in self.models)

    def _draw_tail(self) -> np.ndarray:
        n = self.n_tail
        model = self.model
        if n == 0:
            return np.zeros((2, 0))
        noise = _diffuse_noise(self._rng, n, model.fs, model.mic_spacing, model.c)
        nfft = sfft.next_fast_len(n + 2 * self.lead, real=True)
        responses = merged_responses(band_responses(model.fs, nfft), self.bands)
        mult = np.full(nfft // 2 + 1, 2.0)  # rfft bins' multiplicities (Parseval)
        mult[0] = 1.0
        if nfft % 2 == 0:
            mult[-1] = 1.0
        summed = np.zeros((2, nfft // 2 + 1), dtype=np.complex128)
        for r, m in zip(responses, self.models, strict=True):
            dens = np.zeros(n)
            dens[: m.n_tail] = m.tail_density
            spec = r[None, :] * sfft.rfft(noise * np.sqrt(dens)[None, :], nfft, axis=1)
            # the band's share of a flat spectrum of energy E_b, exactly, per channel
            energy = (np.abs(spec) ** 2 @ mult)[:, None] / nfft
            expected = m.tail_energy_omni * float(mult @ r**2) / nfft
            summed += spec * np.sqrt(expected / np.maximum(energy, 1e-300))
        return self._unwrap(sfft.irfft(summed, nfft, axis=1), n)
