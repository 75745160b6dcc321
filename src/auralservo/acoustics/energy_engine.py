"""Fast energy-domain engine: window energies without waveforms, for parameter sweeps.

For a white source of power ``sigma^2`` the expected window energy (mean
square) at microphone ``i`` is ``sigma^2 sum(h_i**2) + noise`` (DESIGN.md
section 5).  ``sum(h**2)`` comes analytically from the same model as the
signal engine (:class:`~.rir.RIRModel`): squared image amplitudes (paper
eqs. 24-25, with directivity, and air absorption when the zone has it) plus the
analytic diffuse-tail energy.  Images that arrive within the fractional-delay kernel's
span of each other add as amplitudes, with their cross term ``2 a_i a_j rho(dt)``, as in
the signal engine's RIR (with source and microphones at the same height, floor and
ceiling images coincide in pairs; summed incoherently the level was 0.2 dB low on average
and the ILD up to 1 dB off near walls).  No pyroomacoustics call happens per step: the
image structure is cached.

The window energy of a finite window fluctuates.  For a stationary Gaussian
output ``y`` with autocovariance ``R`` the window mean of ``y**2`` over ``N``
samples has ``Var = (2/N) sum_m (1 - |m|/N) R(m)**2`` and, between the two
channels, ``Cov = (2/N) sum_m (1 - |m|/N) R_12(m)**2``.  We evaluate these
sums analytically from the image arrivals (binned at 128 samples), the tail's
energy envelope and the noise powers: a single direct path gives the white
noise value ``CV = sqrt(2/N) = 1/sqrt(B T)`` with ``B = fs/2``; reverberation
(RIR colouring) lowers the effective bandwidth ``B_eff = mean**2 / (Var T)``
to about ``fs/4`` for a diffuse field.  The two channels' fluctuations are
correlated (the source's own window power is common to both): fully for a
direct path, about 0.5 for independent diffuse tails.  Samples are drawn with
gamma marginals of shape ``k = mean**2 / Var`` (about ``B T``, i.e. ``2 B T``
degrees of freedom; Wilson-Hilferty transform) joined by a Gaussian copula
with the model's correlation.  Consecutive calls are independent draws (the
small overlap between successive windows and the tail's memory are ignored).

``bandwidth`` (Hz) declares a band-limited source: the signal terms' degrees
of freedom are scaled by ``bandwidth / (fs/2)`` (an approximation).

Zones crossfade like the signal engine: energies are blended linearly with
the zone weights at the call's time ``t`` (or every ``period`` seconds).

Speed: a closed-loop step must cost a few microseconds.  The per-pose statistics of a
zone come from one compiled kernel (:mod:`._energy_kernels`, numba, cached on disk; the
first call of a fresh checkout compiles it in about 2 s) for omnidirectional and
first-order (:class:`~.directivity.Cardioid`) sources; any other directivity, or a
machine without numba, uses the NumPy reference ``_zone_stats_reference``, which the
kernel equals to rounding (tested).  The engine's parameters are packed for the kernel at
construction: change them by building a new engine.
"""

from __future__ import annotations

import functools
import logging
import math
from collections.abc import Sequence
from types import ModuleType

import numpy as np
from numpy.typing import ArrayLike
from scipy.signal import fftconvolve

from ..acoustics import rir as _rir
from ..core.paper import SAMPLE_RATE, WINDOW_LENGTH
from .bands import band_coherence_table, spectrum_band_powers
from .directivity import Cardioid, Directivity, Omnidirectional
from .rir import (
    MIC_INSET,
    MIC_TOLERANCE,
    OUTSIDE_INSET,
    OUTSIDE_REFERENCE,
    RIRModel,
    as_rng,
    coherent_cross_energy,
    kernel_energy,
    near_walls,
    outside_tail_factor,
    parse_facing,
    reflection_offsets,
)
from .rooms import (
    Environment,
    ShoeboxRoom,
    ZoneFader,
    as_environment,
    energy_weights,
    noise_per_zone,
)

__all__ = ["EnergyEngine", "EnergyStats"]

log = logging.getLogger(__name__)

_BIN = 128  # samples per arrival-time bin for the image-pair sums
#: Octave-band mode: a band with a smaller share of the source's power is not simulated.
MIN_BAND_SHARE = 1e-4
_AIR_STEP = 0.25  # m, spacing of the compiled kernel's air-absorption table
#: ``(2, k)`` fractional-delay kernel energy table (grid, values) for the compiled kernel.
_KERNEL_TABLE = np.ascontiguousarray(np.stack([_rir._FRAC_GRID, _rir._KERNEL_ENERGY]))


class EnergyStats:
    """Mean ``(2,)`` and covariance ``(2, 2)`` of the window energies (left, right)."""

    __slots__ = ("mean", "cov")

    def __init__(self, mean: np.ndarray, cov: np.ndarray):
        self.mean = mean
        self.cov = cov

    @property
    def cv(self) -> np.ndarray:
        """Coefficient of variation per channel."""
        return np.sqrt(np.diag(self.cov)) / self.mean

    @property
    def correlation(self) -> float:
        """Correlation between the two channels' window energies."""
        return float(self.cov[0, 1] / math.sqrt(self.cov[0, 0] * self.cov[1, 1]))

    def __repr__(self) -> str:
        return f"EnergyStats(mean={self.mean}, cv={self.cv}, correlation={self.correlation:.3f})"


class _Zone:
    """Per-zone precomputation: RIR model, tail lag sums, bin weights."""

    def __init__(
        self,
        room: ShoeboxRoom,
        fs: int,
        window: int,
        max_order: int,
        mic_spacing: float,
        c: float,
        directivity: Directivity,
        noise_power: float,
        tail: bool = True,
        band: int | None = None,
    ):
        self.model = RIRModel(
            room,
            fs=fs,
            max_order=max_order,
            tail=tail,
            c=c,
            mic_spacing=mic_spacing,
            directivity=directivity,
            rng=0,  # the tail waveform is never drawn here
            band=band,
        )
        #: octave-band mode: ``(share, band zone)`` per band the source feeds (empty: broadband)
        self.bands: list[tuple[float, _Zone]] = []
        #: coherence table of the images' cross terms (None: the kernel's, white noise)
        self.coherence: np.ndarray | None = None
        self.noise = 10.0 ** (room.noise_db / 10.0) if room.noise_db is not None else noise_power
        self.samples_per_m = fs / c
        self.delay = float(self.model.delay)
        n = window
        lags = np.arange(-(n - 1), n)
        w = 1.0 - np.abs(lags) / n
        p = self.model.tail_density  # per sample, omni
        if p.size:
            nf = 1 << int(math.ceil(math.log2(2 * p.size + 2 * n)))
            pf = np.fft.rfft(p, nf)
            acf = np.fft.irfft(pf * np.conj(pf), nf)  # acf[m] = sum_n p[n] p[n+m]
            acf_lags = acf[np.abs(lags) % nf]
            self.k_tt = float(np.sum(w * acf_lags) - acf[0])  # m != 0
            self.p2 = float(acf[0])
            # G[tau] = sum_m w(m) p(tau + m), tau on the early arrival grid
            n_g = self.model.n_early + 1
            full = _full_convolve(p, w[::-1])  # index k -> tau = k - (n - 1)
            g = np.zeros(n_g)
            k = np.arange(n_g) + (n - 1)
            ok = k < full.size
            g[ok] = full[k[ok]]
            self.g = g
        else:
            self.k_tt = 0.0
            self.p2 = 0.0
            self.g = np.zeros(self.model.n_early + 1)
        n_bins = int(math.ceil((self.model.n_early + 1) / _BIN)) + 1
        self.n_bins = n_bins
        # lag weight w(|b0 - b1|) of two arrival bins: a band of about 2 window / _BIN bins
        # (the full (n_bins, n_bins) matrix would grow with the square of the room size)
        self.wbv = np.ascontiguousarray(
            np.maximum(0.0, 1.0 - np.arange(n_bins) * _BIN / n), dtype=np.float64
        )
        band = int(np.count_nonzero(self.wbv))
        self.wband = np.concatenate([self.wbv[band - 1 : 0 : -1], self.wbv[:band]])
        self.bin_offsets = np.array([[0], [n_bins]])
        self.offset3 = np.array([room.origin[0], room.origin[1], 0.0])
        self.size_t = tuple(float(v) for v in room.size)
        self.size3 = np.array(self.size_t)
        self.damping2 = self.model.structure.damping**2
        self.min_d2 = self.model.min_distance**2
        self.e_tail_omni = self.model.tail_energy_omni
        # compiled-kernel inputs (see _energy_kernels): image table, bin lag weights; the
        # scalar parameters are packed by the engine (_pack)
        st = self.model.structure
        self.img = np.ascontiguousarray(
            np.concatenate([st.signs, st.offsets, self.damping2[:, None]], axis=1),
            dtype=np.float64,
        )
        self.g = np.ascontiguousarray(self.g, dtype=np.float64)
        self.par = np.zeros(0)
        # last statistics (mean_left, mean_right, var_left, cov, var_right), held for a
        # microphone that leaves the zone while it still has weight
        self.out = np.zeros(5)
        self.valid = False

    def air_table(self) -> np.ndarray:
        """Air energy gains on a uniform grid of :data:`_AIR_STEP` m covering every early
        path (empty without air absorption), for the compiled kernel."""
        air = self.model.air
        if air is None:
            return np.zeros(0)
        r_max = self.model.n_early / self.samples_per_m + 2.0 * float(np.max(self.size3)) + 5.0
        grid = np.arange(0.0, r_max + _AIR_STEP, _AIR_STEP)
        return np.interp(grid, *air)

    @property
    def last(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The zone's last ``(mean (2,), cov (2, 2))``, or None."""
        return _unpack(self.out) if self.valid else None

    @last.setter
    def last(self, value: tuple[np.ndarray, np.ndarray] | None) -> None:
        if value is None:
            self.valid = False
            return
        mean, cov = value
        self.out[:] = (mean[0], mean[1], cov[0, 0], cov[0, 1], cov[1, 1])
        self.valid = True


def _full_convolve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.convolve(a, b)`` (full) through FFTs: the same to rounding, far faster."""
    if min(a.size, b.size) < 64:
        return np.convolve(a, b)
    return fftconvolve(a, b)


def _unpack(out: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    m0, m1, v0, c, v1 = out.tolist()
    return np.array([m0, m1]), np.array([[v0, c], [c, v1]])


class EnergyEngine:
    """Expected and fluctuating window energies ``(e_left, e_right)`` per control step.

    Parameters
    ----------
    environment
        An Environment, one ShoeboxRoom or a list of rooms.
    signal_power
        Source power ``sigma^2`` (mean square of the emitted signal).
    fs
        Sampling rate (Hz).
    window
        Energy window in samples (2560 = 10 frames of 256 at 48 kHz, the paper's).
    directivity
        Source directivity (default omnidirectional).
    max_order
        Image-source order (must match the signal engine for like-for-like).
    noise_power
        Ambient noise power per microphone for zones whose ``noise_db`` is None.
    self_noise_power
        Microphone self-noise power, independent per channel.
    gain_mismatch_db
        Right channel gain relative to the left (dB).
    bandwidth
        Source bandwidth (Hz); None for white noise (``fs/2``).
    mic_spacing
        Microphone spacing for the diffuse coherence (m).
    noise_coherence
        ``"diffuse"`` or ``"independent"`` (only the inter-channel covariance).
    period
        Time step (s) assumed between calls when ``t`` is not given.
    c
        Speed of sound.
    tail
        Include the diffuse tail (match the signal engine's ``tail``).
    rng
        Generator (or seed) for the fluctuations.
    zone_noise_power
        Ambient noise power of each zone whose ``noise_db`` is None, one value per zone
        (overrides ``noise_power``).
    spectrum
        Octave-band mode: the source's power spectrum ``(freqs Hz, psd)``
        (:func:`.bands.signal_spectrum`; only its shape counts, ``signal_power`` stays the
        total).  Each of pyroomacoustics' octave bands is simulated with its own wall
        absorption, air and tail (``RIRModel(band=b)``), its images interfering over the
        band's coherence time (:func:`.bands.band_coherence_table`), and the statistics are
        the bands' weighted by the source's band shares.  None (default): broadband.
    """

    def __init__(
        self,
        environment: Environment | ShoeboxRoom | list[ShoeboxRoom],
        signal_power: float = 1.0,
        fs: int = SAMPLE_RATE,
        window: int = WINDOW_LENGTH,
        directivity: Directivity | None = None,
        max_order: int = 3,
        noise_power: float = 0.0,
        self_noise_power: float = 0.0,
        gain_mismatch_db: float = 0.0,
        bandwidth: float | None = None,
        mic_spacing: float = 0.31,
        noise_coherence: str = "diffuse",
        period: float = 0.05,
        c: float = 343.0,
        tail: bool = True,
        rng: np.random.Generator | int | None = None,
        zone_noise_power: Sequence[float] | None = None,
        spectrum: tuple[ArrayLike, ArrayLike] | None = None,
    ):
        self.environment = as_environment(environment)
        shares, spec = _band_shares(spectrum, fs)
        zone_noise = noise_per_zone(zone_noise_power, len(self.environment.zones), noise_power)
        for name, v in (
            ("signal_power", signal_power),
            ("noise_power", noise_power),
            ("self_noise_power", self_noise_power),
        ):
            if not (math.isfinite(float(v)) and float(v) >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {v!r}")
        if isinstance(window, bool) or not isinstance(window, int | np.integer) or window < 2:
            raise ValueError(f"window must be an integer >= 2 samples, got {window!r}")
        if not math.isfinite(float(gain_mismatch_db)):
            raise ValueError(f"gain_mismatch_db must be finite, got {gain_mismatch_db!r}")
        if bandwidth is not None and not (0 < float(bandwidth) <= fs / 2):
            raise ValueError(f"bandwidth must be in (0, fs/2] Hz or None, got {bandwidth!r}")
        if noise_coherence not in ("diffuse", "independent"):
            raise ValueError(
                f"noise_coherence must be 'diffuse' or 'independent', got {noise_coherence!r}"
            )
        if not (math.isfinite(float(period)) and float(period) > 0):
            raise ValueError(f"period must be finite and > 0 s, got {period!r}")
        self.signal_power = float(signal_power)
        self.fs = int(fs)
        self.window = int(window)
        self.directivity = directivity if directivity is not None else Omnidirectional()
        self._omni = isinstance(self.directivity, Omnidirectional)
        self._q = float(self.directivity.directivity_factor)
        self._tail_scale = self.signal_power / self._q
        self.self_noise_power = float(self_noise_power)
        self.gain = 10.0 ** (float(gain_mismatch_db) / 10.0)  # energy gain of the right channel
        self.bandwidth = None if bandwidth is None else float(bandwidth)
        self._dof_signal = 1.0 if bandwidth is None else float(bandwidth) / (fs / 2.0)
        self.period = float(period)
        self._rng = as_rng(rng)
        f = np.linspace(0.0, fs / 2.0, 4097)
        self._gbar = float(np.mean(np.sinc(2.0 * f * mic_spacing / c) ** 2))
        self._noise_gbar = self._gbar if noise_coherence == "diffuse" else 0.0
        self._zones = [
            _Zone(
                room,
                self.fs,
                self.window,
                max_order,
                mic_spacing,
                c,
                self.directivity,
                zone_noise[i],
                bool(tail),
            )
            for i, room in enumerate(self.environment.zones)
        ]
        #: the source's band shares (sum 1) in octave-band mode, None in broadband mode
        self.band_powers = shares
        if shares is not None:
            tables = [band_coherence_table(*spec, b, self.fs, _rir.COHERENCE_STEP)
                      for b in range(shares.size)]  # fmt: skip
            for i, (z, room) in enumerate(zip(self._zones, self.environment.zones, strict=True)):
                z.bands = [
                    (share, _Zone(room, self.fs, self.window, max_order, mic_spacing, c,
                                  self.directivity, zone_noise[i], bool(tail), band=b))
                    for b, share in enumerate(shares.tolist()) if share > 0.0
                ]  # fmt: skip
                for _, zb in z.bands:
                    zb.coherence = tables[zb.model.band]
        self._fader = ZoneFader(len(self._zones), self.environment.crossfade)
        self._clock = -self.period
        self.zone: int | None = None
        mode = _kernel_mode(self.directivity)
        self._kernels = _kernel_module() if mode is not None else None
        self._use_kernel = self._kernels is not None
        if self._use_kernel:
            for z in self._zones:
                z.par = self._pack(z, mode)
                # its arrival-order cache, kept from one pose to the next: the kernel's
                # sort then starts from the last order (the same numbers, less work)
                z.order = self._kernels.new_order(z.img.shape[0])
                for _, zb in z.bands:
                    zb.par = self._pack(zb, mode)
                    zb.order = self._kernels.new_order(zb.img.shape[0])

    def _pack(self, z: _Zone, mode: int) -> np.ndarray:
        """The compiled kernel's scalar parameters for zone ``z`` (see _energy_kernels)."""
        k = self._kernels
        par = np.zeros(k.N_PAR)
        room = z.model.room
        lx, ly, lz = z.size_t
        par[k.P_OX], par[k.P_OY] = float(room.origin[0]), float(room.origin[1])
        par[k.P_LX], par[k.P_LY], par[k.P_LZ] = lx, ly, lz
        par[k.P_SPM] = z.samples_per_m
        par[k.P_DELAY] = z.delay
        par[k.P_NEARLY] = z.model.n_early
        par[k.P_MIND2] = z.min_d2
        par[k.P_ETAIL] = z.e_tail_omni
        par[k.P_NOISE] = z.noise
        par[k.P_KTT] = z.k_tt
        par[k.P_P2] = z.p2
        par[k.P_INSET] = min(OUTSIDE_INSET, 0.25 * min(room.size))  # RIRModel.image_positions
        par[k.P_OUTREF] = OUTSIDE_REFERENCE
        par[k.P_SIGNAL] = self.signal_power
        par[k.P_TAILSCALE] = self._tail_scale
        par[k.P_MODE] = mode
        par[k.P_P] = float(self.directivity.p) if mode == 1 else 1.0
        par[k.P_SELF] = self.self_noise_power
        par[k.P_GBAR] = self._gbar
        par[k.P_NGBAR] = self._noise_gbar
        par[k.P_DOF] = self._dof_signal
        par[k.P_WINDOW] = self.window
        par[k.P_GAIN] = self.gain
        par[k.P_MICINSET] = MIC_INSET
        par[k.P_TOL] = MIC_TOLERANCE
        par[k.P_LATEW] = 1.0  # no late fit: factor exp(0) (1 + 0)
        late = z.model.late
        if late is not None and z.e_tail_omni > 0.0:  # rir.RIRModel.pose_tail_factor
            par[k.P_LATEA] = late.log_a - math.log(z.e_tail_omni)
            par[k.P_LATEB] = late.slope
            par[k.P_LATER] = late.r_max
            par[k.P_LATEG] = late.gain if late.width > 0.0 else 0.0
            par[k.P_LATEW] = late.width if late.width > 0.0 else 1.0
        air = z.air_table()
        coh = _rir.coherence_table() if z.coherence is None else z.coherence
        par[k.P_AIRN] = air.size
        par[k.P_AIRDR] = _AIR_STEP
        par[k.P_AIRAT] = k.N_PAR
        par[k.P_COHN] = coh.size
        par[k.P_COHDX] = _rir.COHERENCE_STEP
        par[k.P_COHAT] = k.N_PAR + air.size
        return np.concatenate([par, air, coh])

    def reseed(self, rng: np.random.Generator | int | None) -> None:
        """Start afresh with a new random stream: the same as a new engine with this ``rng``,
        without recomputing the image sources."""
        self.reset()
        self._rng = as_rng(rng)

    def reset(self) -> None:
        """Forget the zone fade and the clock."""
        self._fader.reset()
        self._clock = -self.period
        self.zone = None
        for z in self._zones:
            z.last = None
            for _, zb in z.bands:
                zb.last = None

    def models(self) -> list[RIRModel]:
        """The per-zone RIR models."""
        return [z.model for z in self._zones]

    # -- core ---------------------------------------------------------------------------------
    def _check(self, source_xyz: ArrayLike, facing: ArrayLike, mic_xyz: ArrayLike):
        src = np.asarray(source_xyz, dtype=np.float64)
        mics = np.asarray(mic_xyz, dtype=np.float64)
        if src.shape != (3,) or not math.isfinite(float(src.sum())):
            raise ValueError(f"source_xyz must be a finite (3,) position, got {source_xyz!r}")
        if mics.shape != (2, 3) or not math.isfinite(float(mics.sum())):
            raise ValueError(
                f"mic_xyz must be a finite (2, 3) array (left, right), got {mic_xyz!r}"
            )
        if isinstance(facing, float | int) and not isinstance(facing, bool):
            if not math.isfinite(facing):
                raise ValueError(f"facing must be finite, got {facing!r}")
            fac = np.array([math.cos(facing), math.sin(facing), 0.0])
        else:
            fac = parse_facing(facing)
        return src, fac, mics

    def _pose(self, source_xyz: ArrayLike, facing: ArrayLike, mic_xyz: ArrayLike) -> tuple:
        """Validated pose as 12 floats: source, left mic, right mic, unit facing (world).

        The same checks and errors as :meth:`_check`, without its array operations on the
        common path (a heading angle as facing).
        """
        src = np.asarray(source_xyz, dtype=np.float64)
        mics = np.asarray(mic_xyz, dtype=np.float64)
        if src.shape == (3,) and mics.shape == (2, 3):
            sx, sy, sz = src.tolist()
            (ax, ay, az), (bx, by, bz) = mics.tolist()
            if (
                math.isfinite(sx + sy + sz)
                and math.isfinite(ax + ay + az + bx + by + bz)
                and isinstance(facing, float | int)
                and not isinstance(facing, bool)
                and math.isfinite(facing)
            ):
                return (sx, sy, sz, ax, ay, az, bx, by, bz, math.cos(facing), math.sin(facing), 0.0)
        src, fac, mics = self._check(source_xyz, facing, mic_xyz)  # raises if invalid
        return (*src.tolist(), *mics.ravel().tolist(), *fac.tolist())

    def _zone_stats(self, z: _Zone, pose: tuple, strict: bool) -> list[float] | None:
        """Zone ``z``'s ``[mean_l, mean_r, var_l, cov, var_r]``; None if it has none."""
        if z.bands:  # octave bands: the bands' statistics weighted by the source's shares
            acc = [0.0] * 5
            for share, zb in z.bands:
                st = self._zone_stats(zb, pose, strict)
                if st is None:
                    return None
                for k in range(5):
                    acc[k] += share * st[k]
            return acc
        if self._use_kernel:
            kernels = self._kernels
            status = kernels.zone_stats_ordered(*pose, z.par, z.img, z.g, z.wbv, _KERNEL_TABLE,
                                                z.out, z.order)  # fmt: skip
            if status == kernels.OK:
                z.valid = True
                return z.out.tolist()
            if strict:
                _outside(z, pose)
            return z.out.tolist() if z.valid else None
        src = np.array(pose[:3])
        mics = np.array(pose[3:9]).reshape(2, 3)
        fac = np.array(pose[9:])
        st = _zone_stats_reference(self, z, src, fac, mics, strict)
        if st is None:
            return None
        return [st[0][0], st[0][1], st[1][0, 0], st[1][0, 1], st[1][1, 1]]

    def _moments(self, pose: tuple, t: float | None) -> list[float]:
        """Advance the clock and the zone fade; blended ``[m_l, m_r, var_l, cov, var_r]``."""
        if t is None:
            t = self._clock + self.period
        elif not math.isfinite(float(t)):
            raise ValueError(f"t must be finite, got {t!r}")
        self._clock = float(t)
        if len(self._zones) == 1:
            self.zone = 0
            return self._zone_stats(self._zones[0], pose, True)
        env = self.environment
        rx, ry = 0.5 * (pose[3] + pose[6]), 0.5 * (pose[4] + pose[7])
        target = env.weights_at(rx, ry, env._zone_for(rx, ry, pose[0], pose[1]))
        zone = max(range(len(target)), key=target.__getitem__)  # first maximum, as argmax
        self.zone = zone
        fader = self._fader
        if fader.time is not None and fader.weights.tolist() == target:
            fader.time = self._clock  # settled: ZoneFader.advance would return the same
            weights = target
        else:
            weights = fader.advance(np.array(target), self._clock).tolist()
        stats = {}
        for i, z in enumerate(self._zones):
            if weights[i] <= 0:
                z.last = None
                continue
            st = self._zone_stats(z, pose, i == zone)
            if st is not None:
                stats[i] = st
        if len(stats) == 1:
            return list(next(iter(stats.values())))
        # energy shares of the zones that can be heard, as the signal engine blends them
        shares = energy_weights(np.array([weights[i] for i in stats]))
        acc = [0.0] * 5
        for share, st in zip(shares.tolist(), stats.values()):
            for k in range(5):
                acc[k] += share * st[k]
        return acc

    def statistics(
        self, source_xyz: ArrayLike, facing: ArrayLike, mic_xyz: ArrayLike, t: float | None = None
    ) -> EnergyStats:
        """Mean and covariance of the window energies at this pose (advances the zone clock)."""
        m0, m1, v0, c, v1 = self._moments(self._pose(source_xyz, facing, mic_xyz), t)
        return EnergyStats(np.array([m0, m1]), np.array([[v0, c], [c, v1]]))

    def mean_energies(
        self, source_xyz: ArrayLike, facing: ArrayLike, mic_xyz: ArrayLike, t: float | None = None
    ) -> np.ndarray:
        """Expected window energies ``(2,)`` (left, right), no fluctuation."""
        m = self._moments(self._pose(source_xyz, facing, mic_xyz), t)
        return np.array(m[:2])

    def energies(
        self, source_xyz: ArrayLike, facing: ArrayLike, mic_xyz: ArrayLike, t: float | None = None
    ) -> np.ndarray:
        """One draw of the window energies ``(2,)`` (left, right): gamma marginals, correlated."""
        m0, m1, v0, c, v1 = self._moments(self._pose(source_xyz, facing, mic_xyz), t)
        return self._draw(m0, m1, v0, c, v1)

    def _draw(self, m0: float, m1: float, c00: float, c01: float, c11: float) -> np.ndarray:
        """One draw for means ``m0, m1`` and covariance entries (see :meth:`sample`)."""
        v0 = max(c00, 1e-300)
        v1 = max(c11, 1e-300)
        rho = min(max(c01 / math.sqrt(v0 * v1), -0.999), 0.999)
        a0 = 1.0 / (9.0 * max(m0 * m0 / v0, 1.0))
        a1 = 1.0 / (9.0 * max(m1 * m1 / v1, 1.0))
        g0, g1 = self._rng.standard_normal(2).tolist()
        z1 = rho * g0 + math.sqrt(1.0 - rho * rho) * g1
        b0 = max(1.0 - a0 + g0 * math.sqrt(a0), 0.0)
        b1 = max(1.0 - a1 + z1 * math.sqrt(a1), 0.0)
        return np.array([m0 * b0**3, m1 * b1**3])

    def sample(self, stats: EnergyStats, size: int | None = None) -> np.ndarray:
        """Draw window energies from ``stats``: ``(2,)`` or ``(size, 2)``."""
        mean, cov = stats.mean, stats.cov
        m0, m1 = float(mean[0]), float(mean[1])
        if size is None:
            return self._draw(m0, m1, float(cov[0, 0]), float(cov[0, 1]), float(cov[1, 1]))
        v0 = max(float(cov[0, 0]), 1e-300)
        v1 = max(float(cov[1, 1]), 1e-300)
        rho = min(max(float(cov[0, 1]) / math.sqrt(v0 * v1), -0.999), 0.999)
        a0 = 1.0 / (9.0 * max(m0 * m0 / v0, 1.0))
        a1 = 1.0 / (9.0 * max(m1 * m1 / v1, 1.0))
        g = self._rng.standard_normal((int(size), 2))
        z0 = g[:, 0]
        z1 = rho * g[:, 0] + math.sqrt(1.0 - rho * rho) * g[:, 1]
        b0 = np.maximum(1.0 - a0 + z0 * math.sqrt(a0), 0.0)
        b1 = np.maximum(1.0 - a1 + z1 * math.sqrt(a1), 0.0)
        return np.stack([m0 * b0**3, m1 * b1**3], axis=1)


@functools.cache
def _kernel_module() -> ModuleType | None:
    """The compiled per-pose kernel (imported on first use: numba loads in ~0.2 s), or None.

    None when numba is not installed: the engine then uses the NumPy reference.
    """
    try:
        from ..acoustics import _energy_kernels
    except ImportError:  # pragma: no cover - numba missing
        log.warning("numba is not available: the energy engine uses its NumPy path (slower)")
        return None
    if _energy_kernels.BIN != _BIN:  # pragma: no cover
        raise RuntimeError("energy kernel bin size differs from the engine's")
    return _energy_kernels


def _band_shares(spectrum, fs: int) -> tuple[np.ndarray | None, tuple | None]:
    """The source's octave-band shares (sum 1) and ``(freqs, psd)``, or ``(None, None)``."""
    if spectrum is None:
        return None, None
    try:
        freqs, psd = (np.asarray(v, dtype=np.float64) for v in spectrum)
        shares = spectrum_band_powers(freqs, psd, fs)
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"spectrum must be (freqs in Hz, power spectral density), two 1-D arrays of the "
            f"same length, finite, psd >= 0 and not all 0: {exc}"
        ) from None
    # bands with less than MIN_BAND_SHARE of the power (a speech source's 8 and 16 kHz
    # bands hold Welch's leakage) are not simulated; the others are renormalised
    shares = np.where(shares >= MIN_BAND_SHARE, shares, 0.0)
    return shares / shares.sum(), (freqs, psd)


def _kernel_mode(d: Directivity) -> int | None:
    """The compiled kernel's directivity mode: 0 omni, 1 ``|p + (1 - p) cos|``, else None."""
    if isinstance(d, Omnidirectional):
        return 0
    if isinstance(d, Cardioid) and type(d).gain is Cardioid.gain:
        return 1
    return None  # a pattern the kernel does not know: NumPy reference path


def _outside(z: _Zone, pose: tuple) -> None:
    room = z.model.room
    mics = [list(pose[3:6]), list(pose[6:9])]
    raise ValueError(
        f"mic_xyz {mics} is outside the room {room.name!r} (origin {room.origin}, size {room.size})"
    )


def _zone_stats_reference(
    eng: EnergyEngine, z: _Zone, src: np.ndarray, fac: np.ndarray, mics: np.ndarray, strict: bool
) -> tuple[np.ndarray, np.ndarray] | None:
    """One zone's ``(mean (2,), cov (2, 2))`` in NumPy: the reference of the compiled kernel.

    None if a microphone is outside the zone (beyond MIC_TOLERANCE) and the zone has no
    previous statistics; ValueError instead when ``strict``.  Used for directivities the
    kernel does not know, and by the tests.
    """
    local = mics - z.offset3
    (x0, y0, z0), (x1, y1, z1) = local.tolist()
    lx, ly, lz = z.size_t
    tol = MIC_TOLERANCE
    if not (
        -tol <= x0 <= lx + tol
        and -tol <= x1 <= lx + tol
        and -tol <= y0 <= ly + tol
        and -tol <= y1 <= ly + tol
        and -tol <= z0 <= lz + tol
        and -tol <= z1 <= lz + tol
    ):
        if strict:
            room = z.model.room
            raise ValueError(
                f"mic_xyz {mics.tolist()} is outside the room {room.name!r} "
                f"(origin {room.origin}, size {room.size})"
            )
        return z.last
    st = z.model.structure
    img, extra = z.model.image_positions(src - z.offset3)  # (n, 3) image sources, eq. 24
    diff = reflection_offsets(local, img, z.size3, near_walls(local, z.size3))  # (2, n, 3)
    dist2 = np.maximum(np.einsum("mnk,mnk->mn", diff, diff), z.min_d2)
    dist = np.sqrt(dist2)
    if extra > 0.0:  # source outside the zone (see RIRModel.image_positions)
        geo = dist
        dist = dist.copy()
        dist[:, 1:] += extra
        dist2 = dist * dist
    else:
        geo = dist
    amp2 = z.damping2 / dist2
    if z.model.air is not None:  # the compiled kernel's table (grid of _AIR_STEP m)
        table = z.air_table()
        amp2 = amp2 * np.interp(dist, np.arange(table.size) * _AIR_STEP, table)
    if not eng._omni:
        cos = np.einsum("mnk,nk->mn", diff, st.signs * fac) / geo
        amp2 = amp2 * eng.directivity.gain(np.clip(cos, -1.0, 1.0)) ** 2
    t = dist * z.samples_per_m
    e = (eng.signal_power * kernel_energy(t - np.floor(t))) * amp2  # image energies
    # coherent images: the interference of images closer than the kernel's span
    cross = coherent_cross_energy(np.sqrt(eng.signal_power * amp2), t, z.coherence)
    # arrival sample; paths longer than the early RIR (a mic or source outside the zone)
    # are held at its end, as the signal engine truncates them
    idx = np.minimum((t + z.delay).astype(np.int64), z.model.n_early)
    e_img = e.sum(axis=1) + cross
    tail_scale = eng._tail_scale * outside_tail_factor(extra)
    tail_scale *= z.model.pose_tail_factor(src - z.offset3, local)
    e_tail = z.e_tail_omni * tail_scale
    noise_amb = z.noise
    noise = noise_amb + eng.self_noise_power
    # -- fluctuation: lag-weighted second moments (module doc) --
    nb = z.n_bins
    bins = idx // _BIN
    h = np.bincount((bins + z.bin_offsets).ravel(), weights=e.ravel(), minlength=2 * nb)
    h = h.reshape(2, nb)
    # (2, 2): sum_jl e_j e_l w(tau_j - tau_l), the banded lag weights as a convolution
    half = (z.wband.size - 1) // 2
    wh = np.stack([np.convolve(h[m], z.wband)[half : half + nb] for m in (0, 1)])
    pairs = h @ wh.T
    e2 = np.einsum("mn,mn->m", e, e)
    # same image at both mics: exact lag weight instead of the binned one
    # (the binned weight of a pair in bins b0, b1 is 1 - |b0 - b1| _BIN / N)
    corr_same = (
        float(np.dot(e[0] * e[1], np.abs(bins[0] - bins[1]) * _BIN - np.abs(idx[0] - idx[1])))
        / eng.window
    )
    it = tail_scale * np.einsum("mn,mn->m", e, z.g[idx])
    ts2 = tail_scale**2
    ktt = ts2 * z.k_tt
    es0 = float(e_img[0]) + e_tail
    es1 = float(e_img[1]) + e_tail
    it0, it1 = float(it[0]), float(it[1])
    s00 = es0 * es0 + float(pairs[0, 0] - e2[0]) + 2.0 * it0 + ktt
    s11 = es1 * es1 + float(pairs[1, 1] - e2[1]) + 2.0 * it1 + ktt
    s01 = float(pairs[0, 1]) + corr_same + it0 + it1 + ktt + ts2 * z.p2
    s01 += eng._gbar * e_tail * e_tail
    d = eng._dof_signal
    c2 = 2.0 / eng.window
    var0 = c2 * (s00 / d + 2.0 * es0 * noise + noise * noise)
    var1 = c2 * (s11 / d + 2.0 * es1 * noise + noise * noise)
    cov = c2 * (s01 / d + eng._noise_gbar * noise_amb * noise_amb)
    g1 = eng.gain
    out_mean = np.array([es0 + noise, g1 * (es1 + noise)])
    out_cov = np.array([[var0, g1 * cov], [g1 * cov, g1 * g1 * var1]])
    z.last = (out_mean, out_cov)
    return out_mean, out_cov
