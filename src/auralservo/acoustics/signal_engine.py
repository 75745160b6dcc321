"""Signal-level engine: the two-channel signal a moving robot hears.

At every control step (:meth:`SignalEngine.render` call) the engine computes
the RIRs at the current poses (:class:`~.rir.RIRModel`: early image sources,
paper eqs. 24-25, plus the fixed diffuse tail of DESIGN.md section 5) and
passes the source signal through them by time-varying convolution:

* the early part changes every step.  The block is filtered by both the
  previous and the new early RIR (exact FFT overlap-save over the signal's
  history) and the two outputs are crossfaded over the block, so the filter
  moves continuously and block boundaries do not click.  The crossfade is
  energy-preserving (``interpolation="crossfade"``, the default): two RIRs
  50 ms apart on a moving robot have delays a few samples apart, so their
  outputs are partly incoherent and a plain linear crossfade
  ``(1 - a) y_old + a y_new`` loses up to 1.8 dB mid-block (-0.95 dB over a
  window at 0.5 m/s).  Each channel is therefore scaled by
  ``sqrt(((1 - a) E_o + a E_n) / ((1 - a)^2 E_o + a^2 E_n + 2 a (1 - a) C))``,
  with ``E_o, E_n`` the energies of the two RIRs and ``C`` their cross-energy,
  all weighted by the source signal's power spectrum: the expected output
  power then moves linearly from the old to the new RIR's, as with a finely
  updated RIR, and the gain is 1 at both ends of the block (smooth, no click).
  ``interpolation="linear"`` keeps the plain crossfade and ``"switch"`` a
  hard switch, for comparison;
* the tail is fixed per episode: the signal's convolution with it is computed ahead
  in large chunks (:class:`.fixed_filter.ChunkedFilter`) and each block is read from
  them; the early RIRs are built by a compiled kernel (:mod:`._rir_kernel`), and the
  last block's RIR spectrum is reused as the next block's old one;
* ``bands="octave"`` simulates each octave band with its own walls, air and tail, as
  pyroomacoustics' multi-band RIRs (:mod:`.band_rirs`): per-band image gains, each
  band's RIR through pyroomacoustics' octave filter bank, summed.  The bank's filters
  are zero-phase, so the summed RIRs start ``lead`` samples early and the engine reads
  the signal that far ahead.  Bands with almost none of the source's power (below
  :data:`.energy_engine.MIN_BAND_SHARE`, measured by Welch's method) are skipped;
* zone changes crossfade over the environment's ``crossfade`` time (early
  parts linearly, since they share the direct sound; independent tails with
  equal-power weights);
* ambient noise is a fixed noise floor per zone (never renormalised per call,
  unlike pyroomacoustics' ``simulate(snr=)`` that would destroy the distance
  cue), diffuse-like: coherent between the microphones as ``sinc(k d)``
  (``noise_coherence="independent"`` for independent channels);
* optional microphone self-noise (independent per channel) and a gain
  mismatch (the right channel is ``gain_mismatch_db`` louder).

The source signal is a 1-D array at ``fs``.  By default it is looped
(``loop=True``): it is taken to have been playing forever, so the very first
block is already in reverberant steady state.  With ``loop=False`` it is
silent before 0 and after its end.

Everything random (tails, noise) comes from the ``rng`` passed in, spawned
into independent streams; the same seed gives the same output.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.fft as sfft
from numpy.typing import ArrayLike
from scipy.signal import welch

from ..core.paper import SAMPLE_RATE
from ._rir_kernel import build_early
from .band_rirs import BandRIRs
from .bands import BAND_MODES, spectrum_band_powers
from .directivity import Directivity, Omnidirectional
from .fixed_filter import ChunkedFilter
from .rir import MIC_TOLERANCE, RIRModel, as_rng
from .rooms import (
    Environment,
    ShoeboxRoom,
    ZoneFader,
    as_environment,
    energy_weights,
    noise_per_zone,
)

__all__ = ["SignalEngine", "noise_power_for_snr", "diffuse_noise_filters", "INTERPOLATIONS"]

#: Ways of moving the early RIR from one block to the next (see the module doc).
INTERPOLATIONS = ("crossfade", "linear", "switch")

log = logging.getLogger(__name__)


def noise_power_for_snr(
    snr_db: float,
    room: ShoeboxRoom,
    source_xyz: ArrayLike,
    facing: ArrayLike,
    mic_xyz: ArrayLike,
    signal_power: float = 1.0,
    directivity: Directivity | None = None,
    max_order: int = 3,
    fs: int = SAMPLE_RATE,
    c: float = 343.0,
) -> float:
    """Ambient noise power per microphone that gives ``snr_db`` at this (desired) pose.

    SNR = mean over the two microphones of the expected signal power
    (``signal_power * sum(h**2)``, early images plus analytic tail) over the
    noise power.  The paper's Fig. 5 setting is about 20 dB at the desired pose.
    """
    snr_db = float(snr_db)
    if not math.isfinite(snr_db):
        raise ValueError(f"snr_db must be finite, got {snr_db!r}")
    if not (math.isfinite(signal_power) and signal_power > 0):
        raise ValueError(f"signal_power must be finite and > 0, got {signal_power!r}")
    model = RIRModel(room, fs=fs, max_order=max_order, c=c, directivity=directivity, rng=0)
    gains = model.expected_energy_gains(source_xyz, facing, mic_xyz)
    return float(signal_power * np.mean(gains) / 10.0 ** (snr_db / 10.0))


def diffuse_noise_filters(
    spacing: float, fs: int = SAMPLE_RATE, c: float = 343.0, n_taps: int = 255
) -> tuple[np.ndarray, np.ndarray, int]:
    """Coherence FIRs: ``(delay(n1), g_a*n1 + g_b*n2)`` has the diffuse coherence sinc(k d).

    Returns ``(g_a, g_b, delay)``.

    Zero-phase designs (inverse FFT of ``sinc(kd)`` and ``sqrt(1 - sinc^2)``)
    made causal by a delay of ``n_taps // 2`` samples, Hann-windowed, and
    normalised so that the second channel keeps unit power.
    """
    nfft = 8192
    f = np.fft.rfftfreq(nfft, 1.0 / fs)
    gamma = np.sinc(2.0 * f * spacing / c)
    half = n_taps // 2
    win = np.hanning(n_taps + 2)[1:-1]
    taps = []
    for resp in (gamma, np.sqrt(np.maximum(1.0 - gamma**2, 0.0))):
        ir = np.fft.irfft(resp, n=nfft)
        ir = np.roll(ir, half)[:n_taps] * win
        taps.append(ir)
    g_a, g_b = taps
    norm = math.sqrt(float(np.sum(g_a**2) + np.sum(g_b**2)))
    return g_a / norm, g_b / norm, half


class _Noise:
    """Streaming ambient noise of unit power per channel (diffuse-coherent or independent)."""

    def __init__(self, rng: np.random.Generator, coherence: str, spacing: float, fs: int, c: float):
        self.rng = rng
        self.coherent = coherence == "diffuse"
        if self.coherent:
            self.g_a, self.g_b, self.delay = diffuse_noise_filters(spacing, fs, c)
            self.hist = self.rng.standard_normal((2, self.g_a.size - 1))
            self._spectra: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def draw(self, n: int) -> np.ndarray:
        new = self.rng.standard_normal((2, n))
        if not self.coherent:
            return new.T
        x = np.concatenate([self.hist, new], axis=1)
        m = self.g_a.size
        self.hist = x[:, -(m - 1) :]
        nf = sfft.next_fast_len(x.shape[1], real=True)
        spec = sfft.rfft(x, nf, axis=1)
        filters = self._spectra.get(nf)
        if filters is None:
            filters = self._spectra[nf] = (sfft.rfft(self.g_a, nf), sfft.rfft(self.g_b, nf))
        ga, gb = filters
        ch1 = sfft.irfft(spec[0] * ga + spec[1] * gb, nf)[m - 1 : m - 1 + n]
        ch0 = x[0, m - 1 - self.delay : m - 1 - self.delay + n]
        return np.stack([ch0, ch1], axis=1)


@dataclass
class _ZoneState:
    model: RIRModel
    power: float  # ambient noise power of the zone
    bands: BandRIRs | None = None  # octave-band mode: the zone's band RIRs
    prev_early: np.ndarray | None = None  # (2, n_early), last RIR used (direct + reflections)
    prev_refl: np.ndarray | None = None  # last reflections-only RIR (while zones blend)
    parts: tuple[np.ndarray, np.ndarray] | None = None  # last image amplitudes, distances
    prev_tail_amp: float | None = None  # tail amplitude factor of the last block
    tail_stream: ChunkedFilter | None = None  # the signal through the fixed tail
    # spectra of the last RIR per attribute: (rir, fft length, its rfft)
    spectra: dict[str, tuple[np.ndarray, int, np.ndarray]] = field(default_factory=dict)


class SignalEngine:
    """Streaming two-channel renderer (channel 0 = left, 1 = right) at ``fs``.

    Parameters
    ----------
    environment
        An :class:`~.rooms.Environment`, one :class:`~.rooms.ShoeboxRoom` or a list of rooms.
    signal
        The source signal, 1-D array at ``fs`` (e.g. ``rng.standard_normal(n)``).
    fs
        Sampling rate (Hz).
    directivity
        Source directivity (default omnidirectional).
    max_order
        Image-source order of the per-step early part.
    mic_spacing
        Microphone spacing for the tail's and the noise's coherence (m).
    noise_power
        Ambient noise power per microphone, for zones whose ``noise_db`` is None.
    self_noise_power
        Microphone self-noise power, independent per channel.
    gain_mismatch_db
        The right channel's gain relative to the left (dB).
    noise_coherence
        ``"diffuse"`` (sinc(k d) coherent) or ``"independent"``.
    interpolation
        ``"crossfade"`` (default: energy-preserving crossfade, no clicks, no level
        loss in motion), ``"linear"`` (plain linear crossfade: loses level in motion)
        or ``"switch"`` (hard RIR switch at block starts: clicks).
    loop
        Loop the signal (steady state from the start) or pad it with silence.
    tail
        Include the diffuse tail.
    c
        Speed of sound.
    rng
        Generator (or seed) for every random stream.
    zone_noise_power
        Ambient noise power of each zone whose ``noise_db`` is None, one value per zone
        (overrides ``noise_power``).
    bands
        ``"broadband"`` (default) or ``"octave"``: each octave band with its own wall
        absorption, air and tail (module doc).
    """

    def __init__(
        self,
        environment: Environment | ShoeboxRoom | list[ShoeboxRoom],
        signal: ArrayLike,
        fs: int = SAMPLE_RATE,
        directivity: Directivity | None = None,
        max_order: int = 3,
        mic_spacing: float = 0.31,
        noise_power: float = 0.0,
        self_noise_power: float = 0.0,
        gain_mismatch_db: float = 0.0,
        noise_coherence: str = "diffuse",
        interpolation: str = "crossfade",
        loop: bool = True,
        tail: bool = True,
        c: float = 343.0,
        rng: np.random.Generator | int | None = None,
        zone_noise_power: Sequence[float] | None = None,
        bands: str = "broadband",
    ):
        self.environment = as_environment(environment)
        zone_noise = noise_per_zone(zone_noise_power, len(self.environment.zones), noise_power)
        sig = np.asarray(signal, dtype=np.float64)
        if sig.ndim != 1 or sig.size == 0:
            raise ValueError(f"signal must be a non-empty 1-D array, got shape {sig.shape}")
        if not np.all(np.isfinite(sig)):
            raise ValueError("signal must be finite")
        for name, v in (("noise_power", noise_power), ("self_noise_power", self_noise_power)):
            if not (math.isfinite(float(v)) and float(v) >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {v!r}")
        if not math.isfinite(float(gain_mismatch_db)):
            raise ValueError(f"gain_mismatch_db must be finite, got {gain_mismatch_db!r}")
        if noise_coherence not in ("diffuse", "independent"):
            raise ValueError(
                f"noise_coherence must be 'diffuse' or 'independent', got {noise_coherence!r}"
            )
        if bands not in BAND_MODES:
            raise ValueError(f"bands must be one of {BAND_MODES}, got {bands!r}")
        if interpolation not in INTERPOLATIONS:
            raise ValueError(
                f"interpolation must be one of {INTERPOLATIONS}, got {interpolation!r}"
            )
        self.signal = sig
        self.fs = int(fs)
        self.directivity = directivity if directivity is not None else Omnidirectional()
        self.noise_power = float(noise_power)
        self.self_noise_power = float(self_noise_power)
        self.gain_mismatch_db = float(gain_mismatch_db)
        self.interpolation = interpolation
        self.loop = bool(loop)
        self._psd: tuple[np.ndarray, np.ndarray] | None = None
        self._shares: np.ndarray | None = None
        self._weights: dict[int, np.ndarray] = {}
        root = as_rng(rng)
        streams = root.spawn(len(self.environment) + 2)
        self.bands = bands
        active = self._active_bands() if bands == "octave" else ()
        self._zones = []
        for z, room in enumerate(self.environment.zones):
            model = RIRModel(
                room,
                fs=self.fs,
                max_order=max_order,
                tail=tail,
                c=c,
                mic_spacing=mic_spacing,
                directivity=self.directivity,
                rng=streams[z],
            )
            p = 10.0 ** (room.noise_db / 10.0) if room.noise_db is not None else zone_noise[z]
            band = BandRIRs(model, active, streams[z], tail) if active else None
            self._zones.append(_ZoneState(model=model, power=p, bands=band))
        #: samples the RIRs start before lag 0 (the octave filters' reach; 0 in broadband)
        self.lead = max((zs.bands.lead for zs in self._zones if zs.bands is not None), default=0)
        self._noise = _Noise(streams[-2], noise_coherence, mic_spacing, self.fs, c)
        self._self_noise_rng = streams[-1]
        self._fader = ZoneFader(len(self._zones), self.environment.crossfade)
        self._direct = _ZoneState(model=self._zones[0].model, power=0.0)  # blended direct path
        self._next: int | None = None
        self.zone: int | None = None

    # -- state --------------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget the stream state (previous RIRs, time, zone fade); noise streams continue."""
        for z in self._zones:
            z.prev_early = z.prev_refl = z.parts = None
            z.prev_tail_amp = None
            z.spectra.clear()
        self._direct = _ZoneState(model=self._zones[0].model, power=0.0)
        self._fader.reset()
        self._next = None
        self.zone = None

    @property
    def next_t0(self) -> float | None:
        """Start time (s) the next :meth:`render` call must use, or None before the first."""
        return None if self._next is None else self._next / self.fs

    def models(self) -> list[RIRModel]:
        """The per-zone RIR models (shared tails)."""
        return [z.model for z in self._zones]

    def zone_noise_powers(self) -> np.ndarray:
        """Ambient noise power of each zone."""
        return np.array([z.power for z in self._zones])

    def _signal_psd(self) -> tuple[np.ndarray, np.ndarray]:
        """The source signal's power spectrum (Welch estimate, once per engine)."""
        if self._psd is None:
            seg = min(self.signal.size, 4096)
            f, p = welch(self.signal, fs=self.fs, nperseg=seg, detrend=False)
            self._psd = (f, np.maximum(p, 0.0))
        return self._psd

    def _active_bands(self) -> tuple[int, ...]:
        """Octave bands that hold at least MIN_BAND_SHARE of the signal's power."""
        from .energy_engine import MIN_BAND_SHARE

        shares = spectrum_band_powers(*self._signal_psd(), self.fs)
        return tuple(int(b) for b in np.flatnonzero(shares >= MIN_BAND_SHARE))

    def _amplitudes(self, zs: _ZoneState, src: np.ndarray, facing: ArrayLike, mics: np.ndarray):
        """Image amplitudes (``(2, n)``, or ``(n_bands, 2, n)`` in band mode) and paths."""
        if zs.bands is not None:
            return zs.bands.amplitudes(src, facing, mics)
        return zs.model.early_amplitudes(src, facing, mics)

    def _build(self, zs: _ZoneState, amp: np.ndarray, dist: np.ndarray) -> np.ndarray:
        """The early RIR ``(2, n)`` from :meth:`_amplitudes` (lags from ``-lead``)."""
        if zs.bands is not None:
            return zs.bands.build(amp, dist)
        h = build_early(zs.model, amp, dist)
        return np.pad(h, ((0, 0), (self.lead, 0))) if self.lead else h

    def rirs(self, source_xyz: ArrayLike, source_facing: ArrayLike, mic_xyz: ArrayLike,
             zone: int = 0) -> np.ndarray:  # fmt: skip
        """Zone ``zone``'s full RIRs ``(2, n)`` at a static pose, as :meth:`render`
        applies them (early part, band-summed in band mode, plus the scaled tail); sample
        ``j`` is lag ``j - lead``."""
        zs = self._zones[zone]
        src = np.asarray(source_xyz, dtype=np.float64)
        early = self._build(zs, *self._amplitudes(zs, src, source_facing, mic_xyz))
        if not zs.model.has_tail:
            return early
        tail = zs.model.tail if zs.bands is None else zs.bands.tail
        if zs.bands is None and self.lead:
            tail = np.pad(tail, ((0, 0), (self.lead, 0)))
        out = np.zeros((2, max(early.shape[1], tail.shape[1])))
        out[:, : early.shape[1]] = early
        mics = np.asarray(mic_xyz, dtype=np.float64)
        out[:, : tail.shape[1]] += self._tail_amplitude(zs, src, mics) * tail
        return out

    def expected_energies(
        self, source_xyz: ArrayLike, source_facing: ArrayLike, mic_xyz: ArrayLike, zone: int = 0
    ) -> np.ndarray:
        """Expected power per microphone ``(2,)`` of the source through :meth:`rirs` (no
        noise): the signal's power spectrum (Welch) weighted by ``|H(f)|^2``."""
        h = self.rirs(source_xyz, source_facing, mic_xyz, zone)
        nf = sfft.next_fast_len(h.shape[1], real=True)
        w = self._spectral_weights(nf)
        v = np.ascontiguousarray(sfft.rfft(h, nf, axis=1)).view(np.float64)
        return float(np.mean(self.signal**2)) * ((v * v) @ w) / float(np.sum(w[::2]))

    # -- signal access ------------------------------------------------------------------------
    def _segment(self, a: int, b: int) -> np.ndarray:
        """Signal samples ``[a, b)`` (looped or zero-padded)."""
        n = self.signal.size
        if self.loop:
            if 0 <= a and b <= n:
                return self.signal[a:b]
            return np.take(self.signal, np.arange(a, b) % n)
        out = np.zeros(b - a)
        lo, hi = max(a, 0), min(b, n)
        if hi > lo:
            out[lo - a : hi - a] = self.signal[lo:hi]
        return out

    def _spectral_weights(self, nf: int) -> np.ndarray:
        """Weights of rfft bins for expected output powers, ``(2 (nf // 2 + 1),)``: the
        source signal's power spectrum (Welch estimate, once per engine) times the rfft's
        bin multiplicities, each repeated for a bin's real and imaginary part, so that
        ``sum(w |H|^2)`` over the interleaved parts is proportional to the expected power
        of the signal through ``h``."""
        w = self._weights.get(nf)
        if w is None:
            f_psd, p_psd = self._signal_psd()
            f = np.fft.rfftfreq(nf, 1.0 / self.fs)
            w = np.interp(f, f_psd, p_psd)
            w[1 : (nf + 1) // 2] *= 2.0
            w = np.repeat(w, 2)
            self._weights[nf] = w
        return w

    def _tail_out(self, zs: _ZoneState, i0: int, n: int) -> np.ndarray:
        """Samples ``[i0, i0+n)`` of the signal through the zone's fixed omni tail, at unit
        gain (:meth:`_tail_amplitude` scales it): ``(2, n)``, from precomputed chunks."""
        if zs.tail_stream is None:
            lead = self.lead
            tail = zs.model.tail if zs.bands is None else zs.bands.tail
            if lead and zs.bands is None:
                tail = np.pad(tail, ((0, 0), (lead, 0)))
            zs.tail_stream = ChunkedFilter(lambda a, b: self._segment(a + lead, b + lead), tail)
        return zs.tail_stream.block(i0, n)

    def _tail_amplitude(self, zs: _ZoneState, src: np.ndarray, mics: np.ndarray) -> float:
        """The tail's amplitude factor at this pose (source ``src``, microphones ``mics``,
        world frame): ``1 / sqrt(Q)`` for the source's directivity times the square root of
        the pose's tail factor (:meth:`.rir.RIRModel.source_tail_factor`: a source outside
        the zone, the late level's distance and height terms).  The one place the tail's
        gain is set, for :meth:`render` and :meth:`rirs` alike."""
        model = zs.model
        if zs.bands is not None:  # each band's own late level, weighted as the bands sum
            shares = self._band_shares()
            return model.tail_gain() * math.sqrt(zs.bands.source_tail_factor(src, mics, shares))
        return model.tail_gain() * math.sqrt(model.source_tail_factor(src, mics))

    def _band_shares(self) -> np.ndarray:
        """The source signal's power share per octave band (once per engine)."""
        if self._shares is None:
            self._shares = spectrum_band_powers(*self._signal_psd(), self.fs)
        return self._shares

    def _early_out(
        self, zs: _ZoneState, i0: int, n: int, h_new: np.ndarray, attr: str = "prev_early"
    ) -> np.ndarray:
        """The block through the RIR moving from ``zs.<attr>`` to ``h_new`` (crossfade).

        The new RIR's spectrum is kept: the next block's old RIR is this one, and its
        spectrum is reused when the FFT length is the same."""
        h_old = getattr(zs, attr)
        setattr(zs, attr, h_new)
        if self.interpolation == "switch" or h_old is h_new:
            h_old = None
        L = h_new.shape[1] if h_old is None else max(h_old.shape[1], h_new.shape[1])
        seg = self._segment(i0 - L + 1 + self.lead, i0 + n + self.lead)
        nf = sfft.next_fast_len(seg.size, real=True)
        x = sfft.rfft(seg, nf)
        H_new = sfft.rfft(h_new, nf, axis=1)
        cached = zs.spectra.get(attr)
        zs.spectra[attr] = (h_new, nf, H_new)
        if h_old is None:
            return sfft.irfft(x[None, :] * H_new, nf, axis=1)[:, L - 1 : L - 1 + n]
        if cached is not None and cached[0] is h_old and cached[1] == nf:
            H_old = cached[2]
        else:
            H_old = sfft.rfft(h_old, nf, axis=1)
        H = np.vstack([H_old, H_new])
        both = sfft.irfft(x[None, :] * H, nf, axis=1)[:, L - 1 : L - 1 + n]
        ramp = np.arange(1, n + 1) / n
        out = both[:2] + ramp * (both[2:] - both[:2])
        if self.interpolation == "crossfade":
            out *= self._crossfade_gain(H, nf, ramp)
        return out

    def _crossfade_gain(self, H: np.ndarray, nf: int, ramp: np.ndarray) -> np.ndarray:
        """Per-channel gain ``(2, n)`` that makes the crossfade's expected power move
        linearly from the old RIR's to the new one's (module doc)."""
        w = self._spectral_weights(nf)  # per bin, repeated for the real and imaginary parts
        v = np.ascontiguousarray(H).view(np.float64)  # (4, 2 n_bins): re, im interleaved
        energies = (v * v) @ w  # E_old (2), E_new (2)
        cross = ((v[:2] * v[2:]) @ w)[:, None]  # C (2)
        e_o, e_n = energies[:2, None], energies[2:, None]
        a = ramp[None, :]
        # target (1 - a) E_o + a E_n over (1 - a)^2 E_o + a^2 E_n + 2 a (1 - a) C
        actual = a * (e_o + e_n - 2.0 * cross)
        actual += 2.0 * (cross - e_o)
        actual *= a
        actual += e_o
        np.maximum(actual, 1e-12 * (e_o + e_n) + 1e-300, out=actual)
        gain = a * (e_n - e_o)
        gain += e_o
        np.maximum(gain, 0.0, out=gain)
        gain /= actual
        return np.sqrt(gain, out=gain)

    def _blended_early(
        self, i0: int, n: int, gains: np.ndarray, parts: dict[int, tuple], primary: int
    ) -> np.ndarray:
        """Early sound while several zones carry weight (a doorway, a crossfade).

        The direct sound is the same in every zone and is rendered once; each zone's
        reflections are incoherent with the others', so they take amplitude ``gains``
        (square roots of the energy shares, as the energy engine blends energies).
        """
        first = primary if primary in parts else next(iter(parts))
        amp, dist = parts[first]
        first_zs = self._zones[first]
        if self._direct.prev_early is None:  # entering the blend: continue the direct path
            last = next((zs.parts for zs in self._zones if zs.parts is not None), None)
            if last is not None:
                direct = self._build(first_zs, last[0][..., :1], last[1][:, :1])
                self._direct.prev_early = direct
        direct = self._build(first_zs, amp[..., :1], dist[:, :1])
        out = self._early_out(self._direct, i0, n, direct)
        for z, (amp, dist) in parts.items():
            zs = self._zones[z]
            if zs.prev_refl is None and zs.parts is not None and zs.prev_early is not None:
                old_amp, old_dist = zs.parts  # entering the blend: continue from the last RIR
                zs.prev_refl = self._build(zs, old_amp[..., 1:], old_dist[:, 1:])
            refl = self._build(zs, amp[..., 1:], dist[:, 1:])
            out = out + gains[:, z] * self._early_out(zs, i0, n, refl, "prev_refl")
            zs.prev_early = None  # rebuilt from ``parts`` when the blend ends
        return out

    # -- rendering ----------------------------------------------------------------------------
    def render(
        self,
        t0: float,
        n_samples: int,
        source_xyz: ArrayLike,
        source_facing: ArrayLike,
        mic_xyz: ArrayLike,
    ) -> np.ndarray:
        """The next block ``(n_samples, 2)`` (left, right) heard with these poses.

        ``t0`` (s) must continue the previous block (``next_t0``) unless this is
        the first call after construction or :meth:`reset`.  ``source_facing``
        is a heading angle (rad) or a vector; ``mic_xyz`` is ``(2, 3)`` world
        positions (left, right) and must lie inside the active zone.
        """
        if isinstance(n_samples, bool) or not isinstance(n_samples, int | np.integer):
            raise ValueError(f"n_samples must be a positive integer, got {n_samples!r}")
        n = int(n_samples)
        if n <= 0:
            raise ValueError(f"n_samples must be > 0, got {n}")
        t0 = float(t0)
        if not math.isfinite(t0):
            raise ValueError(f"t0 must be finite, got {t0!r}")
        i0 = int(round(t0 * self.fs))
        if self._next is not None and i0 != self._next:
            raise ValueError(
                f"t0={t0} s does not continue the stream (expected {self._next / self.fs} s); "
                "call reset() to start a new stream"
            )
        src = np.asarray(source_xyz, dtype=np.float64)
        mics = np.asarray(mic_xyz, dtype=np.float64)
        if src.shape != (3,) or not np.all(np.isfinite(src)):
            raise ValueError(f"source_xyz must be a finite (3,) position, got {source_xyz!r}")
        if mics.shape != (2, 3) or not np.all(np.isfinite(mics)):
            raise ValueError(
                f"mic_xyz must be a finite (2, 3) array (left, right), got {mic_xyz!r}"
            )
        target = self.environment.zone_weights(mics.mean(axis=0)[:2], src[:2])
        zone = int(np.argmax(target))
        times = (i0 + np.arange(1, n + 1)) / self.fs
        weights = self._fader.advance(target, (i0 + n) / self.fs, times)  # (n, n_zones)
        self.zone = zone
        out = np.zeros((2, n))
        power: float | np.ndarray = 0.0
        parts: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        for z, zs in enumerate(self._zones):
            if not np.any(weights[:, z] > 0):
                zs.prev_early = zs.prev_refl = zs.parts = None
                zs.prev_tail_amp = None
                continue
            if z == zone or bool(np.all(zs.model.room.contains(mics, margin=-MIC_TOLERANCE))):
                parts[z] = self._amplitudes(zs, src, source_facing, mics)
            elif zs.parts is not None:
                # the robot has left this zone during the fade-out: hold its last RIR
                parts[z] = zs.parts
        # Energy shares of the zones that can be heard (the others give theirs away);
        # amplitudes are their square roots (rooms.energy_weights).
        heard = sorted(parts)
        gains = np.zeros_like(weights)
        single = len(heard) == 1 and bool(np.all(weights[:, heard[0]] > 0))
        if single:  # one zone heard alone: its share is 1 (scalar gains, the same values)
            gains[:, heard[0]] = 1.0
        elif heard:
            gains[:, heard] = np.sqrt(energy_weights(weights[:, heard]))
        if len(parts) == 1:
            ((z, (amp, dist)),) = parts.items()
            zs = self._zones[z]
            if zs.prev_early is None and zs.prev_refl is not None and zs.parts is not None:
                old_amp, old_dist = zs.parts  # leaving a blend: continue from the last RIR
                zs.prev_early = self._build(zs, old_amp, old_dist)
            zs.prev_refl = None
            self._direct.prev_early = None
            out += self._early_out(zs, i0, n, self._build(zs, amp, dist))
        elif parts:
            out += self._blended_early(i0, n, gains, parts, zone)
        for z, zs in enumerate(self._zones):
            if z not in parts:
                continue
            g = 1.0 if single else gains[:, z]
            zs.parts = parts[z]
            if zs.model.has_tail:
                # The tail's level follows the pose (rir.RIRModel.source_tail_factor: a
                # source outside the zone, the late level's distance and height terms);
                # the factor moves linearly over the block so that it does not click.
                amp = self._tail_amplitude(zs, src, mics)
                start = amp if zs.prev_tail_amp is None else zs.prev_tail_amp
                if start == amp:
                    ramp = amp
                else:
                    ramp = start + (amp - start) * np.arange(1, n + 1) / n
                zs.prev_tail_amp = amp
                out += (g * ramp) * self._tail_out(zs, i0, n)
            power = power + g * g * zs.power
        y = out.T
        if np.any(power > 0):
            y = y + self._noise.draw(n) * np.sqrt(power)[..., None]
        if self.self_noise_power > 0:
            y = y + math.sqrt(self.self_noise_power) * self._self_noise_rng.standard_normal((n, 2))
        if self.gain_mismatch_db != 0.0:
            y[:, 1] *= 10.0 ** (self.gain_mismatch_db / 20.0)
        self._next = i0 + n
        return y
