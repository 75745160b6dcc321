"""Per-pose room impulse responses: early image sources plus a fixed diffuse tail.

The early part is the image-source model (paper eqs. 24-25) up to
``max_order`` reflections.  The image structure comes from pyroomacoustics once
per room (:mod:`._images`) and is evaluated in NumPy for every pose, so a
control step never calls pyroomacoustics.  Amplitudes follow pyroomacoustics'
convention (``damping / r``, no ``4 pi``) and every RIR carries its global
delay of ``frac_delay_length // 2`` = 40 samples (a Hann-windowed sinc
fractional delay of 81 taps, as in pyroomacoustics), so the early part is
sample-for-sample pyroomacoustics' ISM RIR.

With air absorption (the room's ``air_absorption``, on by default) every path of length
``r`` keeps the energy share ``G(r)`` that pyroomacoustics' air model leaves to white
noise (:func:`.decay.air_energy_gain`): the image amplitudes are scaled by
``sqrt(G(r))``, broadband (the level is right for white noise; the spectrum's tilt is not
simulated), and the tail's energy by ``G(c t)``.

A directional source multiplies each image's amplitude by
``directivity.gain(cos)`` of its emission direction mirrored back into the
real source's frame (per-axis mirror signs of the image).

The late part (DESIGN.md section 5, after gpuRIR and Lehmann and Johansson
2010) is a diffuse tail:

* its energy envelope decays as ``exp(-13.8 t / RT60)`` with the zone's RT60, which is
  the decay of the zone's full image model (its absorption is calibrated so, see
  :mod:`.decay`), so that images and tail decay together;
* it fills in exactly the image-source energy that the truncated ISM misses:
  its density is ``4 pi c / V * C exp(-13.8 t / RT60) * m(c t)``, where
  ``m(R)`` is the fraction of the (damping-weighted) image lattice at distance
  ``R`` with order > ``max_order``, and ``C`` matches the ISM's own energy
  decay where the handover happens (``0 < m < 1``), so the tail continues the
  early part's energy;
* it is scaled by ``1 / Q`` for a source of directivity factor ``Q`` (the
  reverberant field is fed by the total radiated power);
* its waveform is fixed per episode (drawn once from ``rng``), and its level follows the
  pose (:meth:`RIRModel.pose_tail_factor`): the late energy (order > ``max_order``) of the
  zone's full image lattice, fitted once per zone against the source-microphone distance
  and their height difference (:func:`.decay.late_energy_fit`).  The lattice's late energy
  barely depends on distance (less than 0.15 dB per metre: the late part starts long after
  the direct sound, unlike Barron's ``exp(-13.8 r / (c T60))``, which
  ``benchmarks/late_level.py`` measures farther from pyroomacoustics), but it lies 0.4-1.6
  dB below the level the handover constant ``C`` gives, and at equal heights the floor and
  ceiling images of cells ``2n`` and ``-2n`` coincide and add as amplitudes (+1.5 dB,
  lost within a few millimetres of height difference).  Zones whose lattice is too large
  to enumerate keep the handover level;
* it is decorrelated between the two microphones with the coherence of a
  diffuse field, ``sinc(k d)``, by mixing two independent noises per
  frequency bin with the Cholesky factor of the 2x2 coherence matrix;
* each channel is renormalised to the analytic tail energy, so that
  ``expected_energy_gains`` is exact for the tail.
"""

from __future__ import annotations

import functools
import logging
import math

import numpy as np
from numpy.typing import ArrayLike

from ..core.paper import SAMPLE_RATE
from ..rng import as_rng
from ._images import ImageStructure, image_energy_profile, image_structure
from .bands import band_air_coefficients
from .decay import LateFit, air_gain_table, late_energy_fit
from .directivity import Directivity, Omnidirectional
from .rooms import ShoeboxRoom

__all__ = [
    "RIRModel",
    "FRAC_DELAY_LENGTH",
    "MIC_INSET",
    "MIC_TOLERANCE",
    "as_rng",
    "parse_facing",
    "kernel_energy",
    "outside_tail_factor",
    "near_walls",
    "reflection_offsets",
    "late_fit",
]

log = logging.getLogger(__name__)

#: Length of the fractional-delay filter (pyroomacoustics' default).
FRAC_DELAY_LENGTH = 81
_FDL2 = FRAC_DELAY_LENGTH // 2
_TAPS = np.arange(-_FDL2, _FDL2 + 1)
_HANN = np.hanning(FRAC_DELAY_LENGTH)
_SIGNED_HANN = _HANN * np.where(_TAPS % 2 == 0, -1.0, 1.0)  # hann * (-1)^(f+1)
_DECAY = 6.0 * math.log(10.0)  # 13.8: energy exp(-_DECAY t / RT60)

_FRAC_GRID = np.linspace(0.0, 1.0, 65)
_KERNEL_ENERGY = np.array(
    [np.sum((_HANN * np.sinc(_TAPS - f)) ** 2) for f in _FRAC_GRID], dtype=np.float64
)


#: A microphone may stand this far (m) outside the active zone, as when the robot straddles
#: the doorway between two zones that touch; its reflections are then computed from the
#: nearest point inside, while its direct path stays true.
MIC_TOLERANCE = 0.5


#: Reflections are heard from at least this far (m) inside the walls. A microphone closer
#: to a wall (the robot's workspace keeps 0.1 m from real walls, so this happens in the
#: doorway between touching zones) or outside the zone hears them from the nearest point
#: that far inside, and its direct path stays true. Otherwise the wall image of a
#: microphone standing in a doorway would arrive with the direct sound and double it,
#: although a doorway has no wall.
MIC_INSET = 0.1


def near_walls(mics_local: np.ndarray, size: np.ndarray) -> bool:
    """Whether a microphone is within :data:`MIC_INSET` of a wall of the box, or outside."""
    return bool(np.any(mics_local < MIC_INSET) or np.any(mics_local > size - MIC_INSET))


def reflection_offsets(
    mics_local: np.ndarray, images: np.ndarray, size: np.ndarray, near: bool
) -> np.ndarray:
    """Vectors from every image to each microphone, ``(2, n, 3)``; row 0 is the direct path.

    ``near``: a microphone is within :data:`MIC_INSET` of a wall or outside the box (by at
    most :data:`MIC_TOLERANCE`); reflections are then heard from :data:`MIC_INSET` inside.
    """
    if not near:
        return mics_local[:, None, :] - images[None, :, :]
    inset = np.minimum(MIC_INSET, 0.5 * size)
    diff = np.clip(mics_local, inset, size - inset)[:, None, :] - images[None, :, :]
    diff[:, 0, :] = mics_local - images[0]
    return diff


#: Reference distance (m) of :func:`outside_tail_factor`.
OUTSIDE_REFERENCE = 1.0
#: How far inside the zone (m) the reflections of a source outside it start.
OUTSIDE_INSET = 0.25


def outside_tail_factor(extra: float) -> float:
    """Energy factor of a zone's diffuse tail for a source ``extra`` metres outside it.

    Sound from a source in another zone enters through the opening nearest to it; the
    reflections already travel the extra path, and the reverberant field it feeds is
    weakened by the same spherical spreading, (r0 / (r0 + extra))^2 with r0 = 1 m. A crude
    model of coupled rooms: without it, a source far down a corridor would still excite
    the listener's room at full strength and the distance cue would vanish.
    """
    if extra <= 0.0:
        return 1.0
    return (OUTSIDE_REFERENCE / (OUTSIDE_REFERENCE + extra)) ** 2


#: Images closer than this (samples) in arrival time interfere (the kernel's support).
COHERENCE_SPAN = float(FRAC_DELAY_LENGTH - 1)
#: Resolution (samples) of the kernel coherence table.
COHERENCE_STEP = 1.0 / 16.0


def _kernel_coherence_table() -> np.ndarray:
    """``rho(delta)`` on ``0, COHERENCE_STEP, ... COHERENCE_SPAN``: the cross-energy
    ``sum_k k1[k] k2[k]`` of two fractional-delay kernels ``delta`` samples apart, averaged
    over the first one's fractional delay (about ``sinc(delta)``, windowed)."""
    deltas = np.arange(0.0, COHERENCE_SPAN + 0.5 * COHERENCE_STEP, COHERENCE_STEP)
    grid = np.arange(-2 * _FDL2 - 2, 2 * _FDL2 + 3 + int(COHERENCE_SPAN))
    out = np.zeros(deltas.size)
    fracs = (np.arange(16) + 0.5) / 16.0

    def kern(t: float) -> np.ndarray:  # as RIRModel.build writes one image
        ip = math.floor(t)
        k = grid - ip
        inside = np.abs(k) <= _FDL2
        w = np.where(inside, _HANN[np.clip(k + _FDL2, 0, FRAC_DELAY_LENGTH - 1)], 0.0)
        return w * np.sinc(k - (t - ip))

    for f in fracs:
        k1 = kern(f)
        out += np.array([np.dot(k1, kern(f + d)) for d in deltas])
    return out / fracs.size


_COHERENCE = _kernel_coherence_table()


def kernel_coherence(delta: ArrayLike, table: np.ndarray | None = None) -> np.ndarray:
    """Cross-energy of two unit images ``delta`` samples apart (0 beyond the span).
    ``table``: another coherence table on the same step (an octave band's), else the
    kernel's."""
    tab = _COHERENCE if table is None else table
    span = (tab.size - 1) * COHERENCE_STEP
    d = np.abs(np.asarray(delta, dtype=np.float64))
    return np.where(d <= span, np.interp(d, np.arange(tab.size) * COHERENCE_STEP, tab), 0.0)


def coherence_table() -> np.ndarray:
    """The kernel coherence table (copy), for the compiled energy kernel."""
    return _COHERENCE.copy()


def coherent_cross_energy(
    amp: np.ndarray, samples: np.ndarray, table: np.ndarray | None = None
) -> np.ndarray:
    """``(2,)`` interference energy ``2 sum_{i<j} a_i a_j rho(t_j - t_i)`` per microphone.

    ``amp`` and ``samples`` (arrival times in samples) are ``(2, n)``.  Images that
    arrive within the kernel's span add as amplitudes, as in the RIR itself; with source
    and microphones at the same height floor and ceiling images coincide in pairs and
    this term adds up to +3 dB to those pairs.  ``table``: see :func:`kernel_coherence`.
    """
    span = COHERENCE_SPAN if table is None else (table.size - 1) * COHERENCE_STEP
    out = np.zeros(2)
    for m in range(2):
        order = np.argsort(samples[m], kind="stable")
        t = samples[m][order]
        a = amp[m][order]
        total = 0.0
        for lag in range(1, t.size):
            d = t[lag:] - t[:-lag]
            if d.size == 0 or float(np.min(d)) > span:
                break
            total += float(np.sum(a[lag:] * a[:-lag] * kernel_coherence(d, table)))
        out[m] = 2.0 * total
    return out


@functools.lru_cache(maxsize=64)
def late_fit(
    size: tuple[float, float, float],
    absorption: tuple[float, ...],
    max_order: int,
    rt60: float,
    air: bool | float,
    c: float,
    fs: int,
) -> LateFit | None:
    """:func:`.decay.late_energy_fit` with the fractional-delay kernel's coherence and mean
    energy, cached per zone."""
    return late_energy_fit(size, absorption, max_order, rt60, _COHERENCE,
                           float(np.mean(_KERNEL_ENERGY)), air, c, fs)  # fmt: skip


def kernel_energy(frac: ArrayLike) -> np.ndarray:
    """Energy ``sum(k**2)`` of the windowed-sinc fractional-delay kernel (about 0.98-1)."""
    return np.interp(frac, _FRAC_GRID, _KERNEL_ENERGY)


def parse_facing(facing: ArrayLike) -> np.ndarray:
    """Unit facing vector ``(3,)`` from a heading angle (rad, CCW from +x) or a 2/3-vector."""
    f = np.asarray(facing, dtype=np.float64)
    if not np.all(np.isfinite(f)):
        raise ValueError(f"facing must be finite, got {facing!r}")
    if f.ndim == 0:
        return np.array([math.cos(float(f)), math.sin(float(f)), 0.0])
    if f.shape == (2,):
        f = np.array([f[0], f[1], 0.0])
    if f.shape != (3,):
        raise ValueError(f"facing must be a heading angle or a 2/3-vector, got shape {f.shape}")
    n = float(np.linalg.norm(f))
    if n == 0.0:
        raise ValueError("facing must be a non-zero vector")
    return f / n


class RIRModel:
    """Early image sources (per pose) plus a fixed diffuse tail, for one zone.

    Parameters
    ----------
    room
        The zone.
    fs
        Sampling rate (Hz).
    max_order
        Image-source order of the early part (default 3).  An anechoic room
        uses order 0 and no tail.
    tail
        Add the diffuse tail.
    c
        Speed of sound (m/s).
    mic_spacing
        Microphone spacing ``d`` used for the tail's coherence ``sinc(k d)``.
    directivity
        Default source directivity (omnidirectional).
    rng
        Generator for the tail's noise (drawn once, lazily).
    min_distance
        Source-microphone distances are floored at this value (m): near-field
        guard that keeps energies finite if the robot reaches the source.
    band
        Simulate one octave band (index into :func:`.bands.band_centers`): that band's
        wall absorption (:attr:`.ShoeboxRoom.band_absorption`), air ``exp(-m_b r)`` and
        tail decay (:attr:`.ShoeboxRoom.band_rt60s`).  None: broadband.
    """

    def __init__(
        self,
        room: ShoeboxRoom,
        fs: int = SAMPLE_RATE,
        max_order: int = 3,
        tail: bool = True,
        c: float = 343.0,
        mic_spacing: float = 0.31,
        directivity: Directivity | None = None,
        rng: np.random.Generator | int | None = None,
        min_distance: float = 0.05,
        band: int | None = None,
    ):
        if not isinstance(room, ShoeboxRoom):
            raise ValueError(f"room must be a ShoeboxRoom, got {type(room).__name__}")
        if isinstance(fs, bool) or not isinstance(fs, int | np.integer) or fs <= 0:
            raise ValueError(f"fs must be a positive integer (Hz), got {fs!r}")
        if isinstance(max_order, bool) or not isinstance(max_order, int | np.integer):
            raise ValueError(f"max_order must be an integer >= 0, got {max_order!r}")
        if max_order < 0:
            raise ValueError(f"max_order must be >= 0, got {max_order}")
        for name, v in (("c", c), ("mic_spacing", mic_spacing), ("min_distance", min_distance)):
            if not (math.isfinite(float(v)) and float(v) > 0):
                raise ValueError(f"{name} must be finite and > 0, got {v!r}")
        self.room = room
        self.fs = int(fs)
        self.c = float(c)
        self.mic_spacing = float(mic_spacing)
        self.min_distance = float(min_distance)
        self.directivity: Directivity = (
            directivity if directivity is not None else (Omnidirectional())
        )
        self._rng = as_rng(rng)
        self.max_order = 0 if room.is_anechoic else int(max_order)
        self.has_tail = bool(tail) and not room.is_anechoic
        self.delay = _FDL2
        #: ``(distances, energy gains)`` of air absorption, or None when the room has none
        self.air: tuple[np.ndarray, np.ndarray] | None = (
            air_gain_table(self.fs) if room.air_absorption and not room.is_anechoic else None
        )
        #: octave band simulated (None: broadband), its walls and its RT60 (tail decay)
        self.band = band
        late_air: bool | float = self.air is not None
        self.absorption = tuple(room.wall_absorption)
        self.rt60 = room.effective_rt60
        if band is not None:
            n_bands = len(room.band_absorption)
            if isinstance(band, bool) or not isinstance(band, int | np.integer):
                raise ValueError(f"band must be an integer band index or None, got {band!r}")
            if not 0 <= band < n_bands:
                raise ValueError(f"band must lie in [0, {n_bands}), got {band}")
            self.absorption = tuple(room.band_absorption[band])
            self.rt60 = room.band_rt60s[band]
            if self.air is not None:  # the band's air: energy exp(-m r)
                m_air = float(band_air_coefficients(self.fs)[band])
                grid = self.air[0]
                self.air = (grid, np.exp(-m_air * grid))
                late_air = m_air
        self.structure: ImageStructure = image_structure(
            room.size, self.absorption, self.max_order
        )
        self._size = np.asarray(room.size)
        if self.structure.orders[0] != 0 or not np.all(self.structure.signs[0] == 1):
            raise RuntimeError("image structure must start with the direct path")
        self.n_early = self._early_length()
        self._tail: np.ndarray | None = None
        #: the late level against the pose (None: the tail's own level everywhere)
        self.late: LateFit | None = None
        if self.has_tail:
            self._density = self._tail_density()
            self.tail_energy_omni = float(np.sum(self._density))
            self.late = late_fit(tuple(float(v) for v in room.size), self.absorption,
                                 self.max_order, float(self.rt60), late_air, self.c,
                                 self.fs)  # fmt: skip
        else:
            self._density = np.zeros(0)
            self.tail_energy_omni = 0.0
        self.n_tail = int(self._density.size)
        self.n_taps = max(self.n_early, self.n_tail)

    # -- construction helpers ---------------------------------------------------------------
    def _early_length(self) -> int:
        s, o, L = self.structure.signs, self.structure.offsets, self._size
        # per axis, s*p - m spans [-L, L] for s = +1 and [-2L, 0] for s = -1
        lo = np.where(s > 0, -L, -2 * L)
        hi = np.where(s > 0, L, 0.0)
        reach = np.maximum(np.abs(o + lo), np.abs(o + hi))
        d_max = float(np.max(np.linalg.norm(reach, axis=1)))
        return int(math.ceil(d_max / self.c * self.fs)) + 2 * _FDL2 + 2

    def _tail_density(self) -> np.ndarray:
        """Tail energy per sample (omni source), indexed like the RIR (delay included)."""
        room = self.room
        rt = self.rt60
        kappa = _DECAY / rt
        r_max = (self.max_order + 2.0) * float(np.max(self._size))
        radii, e_all, e_kept = image_energy_profile(
            room.size, self.absorption, self.max_order, r_max
        )
        missing = np.clip(1.0 - e_kept / np.maximum(e_all, 1e-300), 0.0, 1.0)
        if self.air is not None:  # the lattice's energy with the air's loss over each path
            e_all = e_all * np.interp(radii, *self.air)
        w = missing * (1.0 - missing)
        if np.sum(w) <= 0:
            w = np.ones_like(missing)
        ok = e_all > 0
        log_c = np.sum((w * (np.log(np.where(ok, e_all, 1.0)) + kappa * radii / self.c))[ok]) / (
            np.sum(w[ok])
        )
        scale = math.exp(float(log_c))
        i_half = int(np.argmax(missing >= 0.5))
        t_end = radii[i_half] / self.c + rt
        n = int(math.ceil(t_end * self.fs)) + self.delay + 1
        t = (np.arange(n) - self.delay) / self.fs
        m = np.interp(self.c * t, radii, missing, left=0.0, right=1.0)
        dens = 4.0 * math.pi * self.c / room.volume * scale * np.exp(-kappa * t) * m / self.fs
        dens[t < 0] = 0.0
        self.tail_scale = scale
        log.debug("tail for %s: C=%.3f, %d taps", room.name or room.size, scale, n)
        return dens

    @property
    def tail_density(self) -> np.ndarray:
        """Expected tail energy per sample (omni source), shape ``(n_tail,)``."""
        return self._density

    @property
    def tail(self) -> np.ndarray:
        """The fixed tail for an omni source, ``(2, n_tail)``; drawn once from the rng."""
        if self._tail is None:
            self._tail = self._draw_tail()
        return self._tail

    def _draw_tail(self) -> np.ndarray:
        n = self.n_tail
        if n == 0:
            return np.zeros((2, 0))
        nfft = n + (n % 2)
        noise = self._rng.standard_normal((2, nfft))
        spec = np.fft.rfft(noise, axis=1)
        f = np.fft.rfftfreq(nfft, 1.0 / self.fs)
        gamma = np.sinc(2.0 * f * self.mic_spacing / self.c)  # sin(kd)/(kd)
        mixed = np.empty_like(spec)
        mixed[0] = spec[0]
        mixed[1] = gamma * spec[0] + np.sqrt(np.maximum(1.0 - gamma**2, 0.0)) * spec[1]
        tail = np.fft.irfft(mixed, n=nfft, axis=1)[:, :n] * np.sqrt(self._density)[None, :]
        energy = np.sum(tail**2, axis=1, keepdims=True)
        return tail * np.sqrt(self.tail_energy_omni / energy)

    # -- poses ------------------------------------------------------------------------------
    def check_pose(
        self, source_xyz: ArrayLike, facing: ArrayLike, mic_xyz: ArrayLike
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Validate and convert to room-local ``(source (3,), facing (3,), mics (2, 3))``."""
        src = np.asarray(source_xyz, dtype=np.float64)
        if src.shape != (3,):
            raise ValueError(f"source_xyz must have shape (3,), got {src.shape}")
        if not np.all(np.isfinite(src)):
            raise ValueError(f"source_xyz must be finite, got {src}")
        mics = np.asarray(mic_xyz, dtype=np.float64)
        if mics.shape != (2, 3):
            raise ValueError(f"mic_xyz must have shape (2, 3) (left, right), got {mics.shape}")
        if not np.all(np.isfinite(mics)):
            raise ValueError(f"mic_xyz must be finite, got {mics}")
        fac = parse_facing(facing)
        src_l = self.room.to_local(src)
        mics_l = self.room.to_local(mics)
        tol = MIC_TOLERANCE
        if np.any(mics_l < -tol) or np.any(mics_l > self._size + tol):
            raise ValueError(
                f"mic_xyz {mics.tolist()} is outside the room {self.room.name!r} "
                f"(origin {self.room.origin}, size {self.room.size})"
            )
        return src_l, fac, mics_l

    def early_amplitudes(
        self,
        source_xyz: ArrayLike,
        facing: ArrayLike,
        mic_xyz: ArrayLike,
        directivity: Directivity | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Image amplitudes and distances, both ``(2, n_images)`` (left, right).

        ``amplitude = damping * gain(cos) / max(r, min_distance)`` (eq. 24 with
        the directivity; pyroomacoustics' 1/r convention).
        """
        src, fac, mics = self.check_pose(source_xyz, facing, mic_xyz)
        return self._amplitudes(src, fac, mics, directivity)

    def image_positions(self, source_local: np.ndarray) -> tuple[np.ndarray, float]:
        """Room-local image sources ``(n_images, 3)`` (row 0 = direct) and an extra path (m).

        A source outside the room (e.g. in the next zone, heard through a door)
        keeps its true direct path, while its reflections start from the
        nearest point inside the room (25 cm inset), as if the sound entered
        there: every reflected path is lengthened by the distance from the
        source to that point (the returned extra path), so no reflection is
        shorter than the direct path.  A crude model of sound through openings;
        the extra path is 0 for a source inside.
        """
        st = self.structure
        x, y, z = source_local.tolist()
        lx, ly, lz = self.room.size
        if 0.0 <= x <= lx and 0.0 <= y <= ly and 0.0 <= z <= lz:
            return st.signs * source_local + st.offsets, 0.0
        # 0.25 m inside, not at the wall: images of a point at the wall pair up with their
        # reflection in that wall and would interfere (coherent in the signal engine only)
        inset = min(OUTSIDE_INSET, 0.25 * min(lx, ly, lz))
        clamped = np.clip(source_local, inset, self._size - inset)
        img = st.signs * clamped + st.offsets
        img[0] = source_local
        return img, float(np.linalg.norm(source_local - clamped))

    def _amplitudes(
        self, src: np.ndarray, fac: np.ndarray, mics: np.ndarray, directivity: Directivity | None
    ) -> tuple[np.ndarray, np.ndarray]:
        st = self.structure
        img, extra = self.image_positions(src)  # (n, 3)
        diff = reflection_offsets(mics, img, self._size, near_walls(mics, self._size))
        dist = np.sqrt(np.einsum("mnk,mnk->mn", diff, diff))
        dist = np.maximum(dist, self.min_distance)
        if extra > 0.0:
            path = dist.copy()
            path[:, 1:] += extra
        else:
            path = dist
        amp = st.damping[None, :] / path
        if self.air is not None:
            amp = amp * np.sqrt(np.interp(path, *self.air))
        d = directivity if directivity is not None else self.directivity
        if not isinstance(d, Omnidirectional):
            # emission direction mirrored into the real source's frame
            cos = np.einsum("mnk,nk->mn", diff, st.signs * fac[None, :]) / dist
            amp = amp * d.gain(np.clip(cos, -1.0, 1.0))
        return amp, path

    def early_rirs(
        self,
        source_xyz: ArrayLike,
        facing: ArrayLike,
        mic_xyz: ArrayLike,
        directivity: Directivity | None = None,
    ) -> np.ndarray:
        """Early (image-source) RIRs ``(2, n_early)`` including the 40-sample global delay."""
        amp, dist = self.early_amplitudes(source_xyz, facing, mic_xyz, directivity)
        return self.build(amp, dist)

    def build(self, amp: np.ndarray, dist: np.ndarray) -> np.ndarray:
        """Early RIRs ``(2, n_early)`` from image amplitudes and distances ``(2, n)``."""
        t = dist * (self.fs / self.c) + self.delay
        ip = np.floor(t).astype(np.int64)
        frac = np.clip(t - ip, 1e-9, 1.0 - 1e-9)
        # sinc(f - frac) = (-1)^(f+1) sin(pi frac) / (pi (f - frac)) for integer f: one sine
        # per image instead of one per tap.
        scale = amp * (np.sin(np.pi * frac) / np.pi)
        vals = (scale[..., None] * _SIGNED_HANN) / (_TAPS - frac[..., None])
        n = self.n_early
        taps = ip[..., None] + _TAPS
        late = taps >= n  # a path longer than the early part (mic or source outside the zone)
        if late.any():  # drop those taps rather than let them spill into the other channel
            vals = np.where(late, 0.0, vals)
            taps = np.minimum(taps, n - 1)
        idx = taps + (np.arange(2) * n)[:, None, None]
        out = np.bincount(idx.ravel(), weights=vals.ravel(), minlength=2 * n)
        return out[: 2 * n].reshape(2, n)

    def tail_gain(self, directivity: Directivity | None = None) -> float:
        """Amplitude factor of the tail: ``1 / sqrt(Q)``."""
        d = directivity if directivity is not None else self.directivity
        return 1.0 / math.sqrt(float(d.directivity_factor))

    def rirs(
        self,
        source_xyz: ArrayLike,
        facing: ArrayLike,
        mic_xyz: ArrayLike,
        directivity: Directivity | None = None,
    ) -> np.ndarray:
        """Full RIRs ``(2, n_taps)``: early images plus the fixed tail (scaled by 1/sqrt(Q))."""
        early = self.early_rirs(source_xyz, facing, mic_xyz, directivity)
        out = np.zeros((2, self.n_taps))
        out[:, : self.n_early] = early
        if self.has_tail:
            factor = self.source_tail_factor(source_xyz, mic_xyz)
            out[:, : self.n_tail] += self.tail_gain(directivity) * math.sqrt(factor) * self.tail
        return out

    def source_tail_factor(self, source_xyz: ArrayLike, mic_xyz: ArrayLike | None = None) -> float:
        """The tail's energy factor for a pose: :func:`outside_tail_factor` of the source's
        world position (1 inside the zone) times :meth:`pose_tail_factor` when the
        microphones ``(2, 3)`` are given."""
        local = self.room.to_local(np.asarray(source_xyz, dtype=np.float64))
        factor = outside_tail_factor(self.image_positions(local)[1])
        if mic_xyz is not None:
            mics = self.room.to_local(np.asarray(mic_xyz, dtype=np.float64))
            factor *= self.pose_tail_factor(local, mics)
        return factor

    def pose_tail_factor(self, source_local: np.ndarray, mics_local: np.ndarray) -> float:
        """Energy factor of the tail for a room-local pose: the full lattice's late energy
        (:attr:`late`) at the distance from the source to the microphones' midpoint and
        their height difference, over the tail's own energy (1 without a fit).  The same
        scalar as the compiled kernel's (``_energy_kernels.late_factor``)."""
        if self.late is None or self.tail_energy_omni <= 0.0:
            return 1.0
        mid = 0.5 * (mics_local[0] + mics_local[1])
        d = source_local - mid
        r = math.sqrt(float(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]))
        return self.late.energy(r, float(d[2])) / self.tail_energy_omni

    def expected_energy_gains(
        self,
        source_xyz: ArrayLike,
        facing: ArrayLike,
        mic_xyz: ArrayLike,
        directivity: Directivity | None = None,
    ) -> np.ndarray:
        """``sum(h**2)`` per microphone ``(2,)``, analytic.

        Sum of squared image amplitudes (times the fractional-delay kernel's
        energy), plus the interference of images that arrive within the kernel's span
        (:func:`coherent_cross_energy`), plus the analytic tail energy ``E_tail / Q``.
        """
        src, fac, mics = self.check_pose(source_xyz, facing, mic_xyz)
        amp, dist = self._amplitudes(src, fac, mics, directivity)
        tail_factor = outside_tail_factor(self.image_positions(src)[1])
        tail_factor *= self.pose_tail_factor(src, mics)
        return self.energy_from_amplitudes(amp, dist, directivity, tail_factor)

    def energy_from_amplitudes(
        self,
        amp: np.ndarray,
        dist: np.ndarray,
        directivity: Directivity | None = None,
        tail_factor: float = 1.0,
    ) -> np.ndarray:
        """``(2,)`` energy gains from image amplitudes and distances (see above)."""
        t = dist * (self.fs / self.c)
        k = kernel_energy(t - np.floor(t))
        e = np.sum(amp**2 * k, axis=1) + coherent_cross_energy(amp, t)
        if self.has_tail:
            d = directivity if directivity is not None else self.directivity
            e = e + tail_factor * self.tail_energy_omni / float(d.directivity_factor)
        return e

    def tail_energy(self, directivity: Directivity | None = None) -> float:
        """Analytic tail energy ``sum(tail**2)`` for this directivity (``E_tail,omni / Q``)."""
        d = directivity if directivity is not None else self.directivity
        return self.tail_energy_omni / float(d.directivity_factor) if self.has_tail else 0.0
