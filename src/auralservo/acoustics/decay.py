"""One meaning of RT60: the decay a zone's image-source model actually has.

``pyroomacoustics.inverse_sabine`` gives the absorption for which Sabine's formula yields
the target RT60, but a specular image-source model with that absorption decays slower:
T30 of 0.735 s for 0.58 s in an 8 x 6 x 3 m room, 2.2 s for 0.7 s in a 12 x 1.8 x 3 m
corridor (DESIGN.md section 5).  Here the absorption is calibrated so that the image
model's own Schroeder T30 equals the target:

* :func:`ism_energy_envelope` sums the energy ``beta^2n G(r) / r^2`` of every image of
  the full lattice (no order limit) into 1 ms bins of arrival time, for a few
  source-receiver pairs spread over the room (``G`` is the air absorption's energy
  factor, :func:`air_energy_gain`).  With the same absorption on every wall the lattice
  is binned once by reflection count, so that any absorption is a matrix product away;
* :func:`t30` measures the decay by Schroeder integration, as
  ``pyroomacoustics.experimental.measure_rt60`` does (from -5 dB to -35 dB, extrapolated
  to 60 dB);
* :func:`calibrate_absorption` finds the uniform absorption whose envelope has the target
  T30 (Brent's method), cached per room.

The same T30 is measured on the full-order pyroomacoustics RIR in ``auralservo validate``.

:func:`late_energy_fit` sums the same lattice's late part (reflection order above the
early model's) for pairs at 0.5-6 m and fits its energy against distance and height
difference: the level of the diffuse tail at each pose (:mod:`.rir`).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import pyroomacoustics as pra
from pyroomacoustics.experimental import measure_rt60
from scipy.optimize import brentq

from ..core.paper import SAMPLE_RATE

__all__ = [
    "air_energy_gain",
    "air_gain_table",
    "ism_energy_envelope",
    "t30",
    "envelope_t30",
    "band_envelope_t30s",
    "calibrate_absorption",
    "envelope_horizon",
    "ENVELOPE_BIN",
    "LateFit",
    "late_energy_fit",
]

#: Width (s) of the arrival-time bins of the energy envelope.
ENVELOPE_BIN = 1e-3
#: Relative source and receiver positions of the envelope (fractions of the room's sides).
_PAIRS = (
    ((0.31, 0.43, 0.37), (0.72, 0.61, 0.52)),
    ((0.62, 0.21, 0.71), (0.18, 0.77, 0.28)),
    ((0.83, 0.68, 0.24), (0.41, 0.27, 0.66)),
    ((0.14, 0.88, 0.55), (0.57, 0.12, 0.81)),
)


@functools.lru_cache(maxsize=16)
def _air_bands(fs: int):
    """pyroomacoustics' air energy absorption per octave band (1/m, at its default
    temperature and humidity) and its octave filter bank."""
    room = pra.ShoeBox([4.0, 4.0, 3.0], fs=int(fs), materials=pra.Material(0.5), max_order=0,
                       air_absorption=True)  # fmt: skip
    return np.asarray(room.air_absorption, dtype=np.float64), room.octave_bands


#: Number of rfft bins of a source spectrum given to :func:`air_energy_gain`.
SPECTRUM_BINS = 257


@functools.lru_cache(maxsize=16)
def air_gain_table(
    fs: int = SAMPLE_RATE, spectrum: tuple[float, ...] | None = None, r_max: float = 4000.0
) -> tuple[np.ndarray, np.ndarray]:
    """``(distances, gains)``: :func:`air_energy_gain` tabulated from 0 to ``r_max`` m
    (for ``np.interp``; the gain falls smoothly with distance)."""
    r = np.concatenate([np.linspace(0.0, 50.0, 251), np.geomspace(50.2, r_max, 200)])
    return r, air_energy_gain(r, fs, spectrum)


def air_energy_gain(
    distance: np.ndarray | float, fs: int = SAMPLE_RATE, spectrum: tuple[float, ...] | None = None
) -> np.ndarray:
    """Broadband energy factor of air absorption over ``distance`` m, pyroomacoustics' model.

    pyroomacoustics attenuates each image's amplitude by ``exp(-m_b r / 2)`` in octave
    band ``b`` and turns the band amplitudes into a filter with its octave filter bank
    (``synthesis``).  The energy a source of power spectrum ``S(f)`` keeps is that
    filter's ``sum_f S |H_r(f)|^2``, relative to the same at ``r = 0``.  ``spectrum``
    gives ``S`` on :data:`SPECTRUM_BINS` rfft bins from 0 to ``fs/2`` (None: white).
    """
    coeffs, bank = _air_bands(int(fs))
    r = np.atleast_1d(np.asarray(distance, dtype=np.float64))
    amp = np.exp(-0.5 * coeffs[None, :] * np.concatenate([[0.0], r])[:, None])
    ir = bank.synthesis(amp)  # (1 + n_r, n_fft)
    resp = np.abs(np.fft.rfft(ir, n=2 * (SPECTRUM_BINS - 1), axis=-1)) ** 2
    s = np.ones(SPECTRUM_BINS) if spectrum is None else np.asarray(spectrum, dtype=np.float64)
    if s.shape != (SPECTRUM_BINS,):
        raise ValueError(f"spectrum must have {SPECTRUM_BINS} values, got {s.shape}")
    e = resp @ s
    g = e[1:] / e[0]
    return g if np.ndim(distance) else g[:1].reshape(())


#: At most this many images (over all pairs) are enumerated; beyond, fewer pairs are used,
#: and beyond one pair the envelope comes from the lattice's directional average.
MAX_IMAGES = 6_000_000


def _pairs_for(size: tuple[float, float, float], t_max: float, c: float) -> int:
    """How many source-receiver pairs the lattice can afford (0: none)."""
    per_pair = 4.0 / 3.0 * math.pi * (c * t_max) ** 3 / (size[0] * size[1] * size[2])
    return min(len(_PAIRS), int(MAX_IMAGES // max(per_pair, 1.0)))


def _lattice(size: tuple[float, float, float], t_max: float, c: float, n_pairs: int):
    """Arrival bins and per-wall reflection counts of every image within ``c t_max`` for the
    first ``n_pairs`` source-receiver pairs.  Returns ``(bins, dist, counts (n, 6))``."""
    L = np.asarray(size, dtype=np.float64)
    r_max = c * t_max
    all_bins, all_dist, all_counts = [], [], []
    for src_f, mic_f in _PAIRS[:n_pairs]:
        p = L * np.asarray(src_f)
        q = L * np.asarray(mic_f)
        axes = [_axis_images(float(p[a]), float(q[a]), float(L[a]), r_max)[1:] for a in range(3)]
        (dx, lx, hx), (dy, ly, hy), (dz, lz, hz) = axes
        r2xy = dx[:, None] ** 2 + dy[None, :] ** 2
        ix, iy = np.nonzero(r2xy <= r_max**2)
        r2 = r2xy[ix, iy][:, None] + dz[None, :] ** 2
        k, iz = np.nonzero(r2 <= r_max**2)
        jx, jy = ix[k], iy[k]
        dist = np.sqrt(r2[k, iz])
        counts = np.stack([lx[jx], hx[jx], ly[jy], hy[jy], lz[iz], hz[iz]], axis=1)
        all_bins.append(np.floor(dist / c / ENVELOPE_BIN).astype(np.int64))
        all_dist.append(dist)
        all_counts.append(counts)
    return np.concatenate(all_bins), np.concatenate(all_dist), np.concatenate(all_counts)


def _n_bins(t_max: float) -> int:
    return int(math.ceil(t_max / ENVELOPE_BIN)) + 1


@functools.lru_cache(maxsize=32)
def _uniform_histogram(
    size: tuple[float, float, float], t_max: float, c: float, air: bool, fs: int
) -> np.ndarray:
    """``H[n, bin]``: sum of ``G(r) / r^2`` over the images of ``n`` reflections."""
    n_pairs = _pairs_for(size, t_max, c)
    if n_pairs == 0:
        return _directional_histogram(size, t_max, c, air, fs)
    bins, dist, counts = _lattice(size, t_max, c, n_pairs)
    n = counts.sum(axis=1)
    w = 1.0 / np.maximum(dist, 1e-3) ** 2
    if air:
        r_tab, g_tab = air_gain_table(fs)
        w = w * np.interp(dist, r_tab, g_tab)
    nb = _n_bins(t_max)
    rows = int(n.max()) + 1
    return np.bincount(n * nb + bins, weights=w, minlength=rows * nb).reshape(rows, nb)


def _directional_histogram(
    size: tuple[float, float, float], t_max: float, c: float, air: bool, fs: int
) -> np.ndarray:
    """Like :func:`_uniform_histogram` from the lattice's average over directions and
    receiver offsets (2000 directions, 27 offsets) for lattices too large to enumerate:
    energy ``4 pi / V E[beta^2n] G`` per metre.  It decays about 1 % faster in rooms and
    up to 5 % faster in narrow corridors than the enumerated lattice."""
    L = np.asarray(size, dtype=np.float64)
    dirs = _fibonacci_sphere(2000)
    g = (np.arange(3) + 0.5) / 3.0
    mu = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    nb = _n_bins(t_max)
    r = (np.arange(nb) + 0.5) * ENVELOPE_BIN * c
    rows = []
    for i in range(nb):
        n = np.zeros((dirs.shape[0], mu.shape[0]), dtype=np.int64)
        for axis in range(3):
            n += np.abs(np.floor(mu[None, :, axis] + r[i] * dirs[:, None, axis] / L[axis])).astype(
                np.int64
            )
        rows.append(np.bincount(n.ravel()))
    n_max = max(row.size for row in rows)
    hist = np.zeros((n_max, nb))
    for i, row in enumerate(rows):
        hist[: row.size, i] = row / (dirs.shape[0] * mu.shape[0])
    hist *= 4.0 * math.pi / (L[0] * L[1] * L[2]) * ENVELOPE_BIN * c
    if air:
        r_tab, g_tab = air_gain_table(fs)
        hist *= np.interp(r, r_tab, g_tab)[None, :]
    return hist


def _fibonacci_sphere(n: int) -> np.ndarray:
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    rho = np.sqrt(1.0 - z**2)
    phi = k * math.pi * (3.0 - math.sqrt(5.0))
    return np.stack([rho * np.cos(phi), rho * np.sin(phi), z], axis=1)


def ism_energy_envelope(
    size: tuple[float, float, float],
    wall_absorption: tuple[float, ...],
    t_max: float,
    c: float = 343.0,
    air: bool | float = True,
    fs: int = SAMPLE_RATE,
) -> np.ndarray:
    """Energy of the full image lattice per 1 ms bin of arrival time, ``(n_bins,)``,
    summed over the envelope's source-receiver pairs (module doc).  ``air``: True for the
    broadband (white-noise) air gain, False for none, or a float, one octave band's air
    energy attenuation ``m`` (1/m, :func:`.bands.band_air_coefficients`)."""
    absorption = tuple(float(a) for a in wall_absorption)
    band_air = not isinstance(air, bool | np.bool_)
    if band_air:  # one octave band's air: energy exp(-m r), m in 1/m
        m_air = float(air)
        if not (math.isfinite(m_air) and m_air >= 0.0):
            raise ValueError(f"air must be a bool or a band coefficient >= 0 (1/m), got {air!r}")
    if len(set(absorption)) == 1:
        hist = _uniform_histogram(
            tuple(size), float(t_max), float(c), False if band_air else bool(air), int(fs)
        )
        if band_air:  # the bin's centre distance (a bin spans 0.34 m)
            r = (np.arange(hist.shape[1]) + 0.5) * ENVELOPE_BIN * float(c)
            hist = hist * np.exp(-m_air * r)[None, :]
        beta2 = 1.0 - absorption[0]
        return np.power(beta2, np.arange(hist.shape[0])) @ hist
    n_pairs = _pairs_for(tuple(size), float(t_max), float(c))
    if n_pairs == 0:  # too large to enumerate: the mean absorption (directional average)
        mean = float(np.mean(absorption))
        return ism_energy_envelope(size, (mean,) * 6, t_max, c, air, fs)
    bins, dist, counts = _lattice(tuple(size), float(t_max), float(c), n_pairs)
    with np.errstate(divide="ignore"):
        logb = np.log(np.maximum(1.0 - np.asarray(absorption), 1e-300))
    w = np.exp(counts @ logb) / np.maximum(dist, 1e-3) ** 2
    if band_air:
        w = w * np.exp(-m_air * dist)
    elif air:
        r_tab, g_tab = air_gain_table(fs)
        w = w * np.interp(dist, r_tab, g_tab)
    return np.bincount(bins, weights=w, minlength=_n_bins(t_max))


def band_envelope_t30s(
    size: tuple[float, float, float],
    absorption: tuple[tuple[float, ...], ...],
    air: tuple[float, ...],
    t_max: tuple[float, ...],
    c: float = 343.0,
) -> tuple[float, ...]:
    """T30 (s) of each octave band's image lattice: band ``b``'s walls ``absorption[b]``,
    air energy ``exp(-air[b] r)``, envelope to ``t_max[b]``.  The lattice is enumerated
    once for the longest horizon (as :func:`ism_energy_envelope`, which it equals band by
    band)."""
    horizon = float(max(t_max))
    n_pairs = _pairs_for(tuple(size), horizon, float(c))
    uniform = all(len(set(a)) == 1 for a in absorption)
    if uniform or n_pairs == 0:
        return tuple(
            envelope_t30(ism_energy_envelope(size, a, t, c, float(m)))
            for a, m, t in zip(absorption, air, t_max, strict=True)
        )
    bins, dist, counts = _lattice(tuple(size), horizon, float(c), n_pairs)
    base = 1.0 / np.maximum(dist, 1e-3) ** 2
    out = []
    for a, m, t in zip(absorption, air, t_max, strict=True):
        nb = _n_bins(float(t))
        keep = bins < nb
        with np.errstate(divide="ignore"):
            logb = np.log(np.maximum(1.0 - np.asarray(a, dtype=np.float64), 1e-300))
        w = np.exp(counts[keep] @ logb - float(m) * dist[keep]) * base[keep]
        out.append(envelope_t30(np.bincount(bins[keep], weights=w, minlength=nb)))
    return tuple(out)


def t30(h: np.ndarray, fs: float) -> float:
    """T30 (s) of an impulse response by Schroeder integration (-5 to -35 dB, times 2):
    ``pyroomacoustics.experimental.measure_rt60(h, fs, decay_db=30)``."""
    return float(measure_rt60(np.asarray(h, dtype=np.float64), fs=fs, decay_db=30))


def envelope_t30(envelope: np.ndarray) -> float:
    """T30 (s) of an energy envelope binned at :data:`ENVELOPE_BIN`."""
    return t30(np.sqrt(np.maximum(envelope, 0.0)), 1.0 / ENVELOPE_BIN)


def envelope_horizon(size: tuple[float, ...], rt60: float, c: float = 343.0) -> float:
    """Length (s) of the envelope used to measure a decay of about ``rt60``: to -54 dB
    plus four crossings of the room, so that the Schroeder curve at -35 dB is exact."""
    return 0.9 * float(rt60) + 4.0 * max(size) / c


@functools.lru_cache(maxsize=128)
def calibrate_absorption(
    size: tuple[float, float, float],
    rt60: float,
    c: float = 343.0,
    air: bool = True,
    fs: int = SAMPLE_RATE,
) -> float:
    """Uniform wall absorption whose full image model has T30 = ``rt60`` (module doc).

    Raises ValueError when no absorption in (0, 1) reaches ``rt60`` (a room too small or
    too dry for it, or air alone absorbing more than ``rt60`` allows).
    """
    rt60 = float(rt60)
    t_max = envelope_horizon(size, rt60, c)

    def miss(alpha: float) -> float:
        return envelope_t30(ism_energy_envelope(size, (alpha,) * 6, t_max, c, air, fs)) - rt60

    lo, hi = 1e-4, 0.999
    f_lo, f_hi = miss(lo), miss(hi)
    if f_hi >= 0.0:
        raise ValueError(
            f"rt60={rt60} s is too short for a {size} m room: its image model decays at "
            f"T30 = {f_hi + rt60:.3g} s even with walls that absorb almost everything"
        )
    if f_lo <= 0.0:
        raise ValueError(
            f"rt60={rt60} s is too long for a {size} m room with air absorption: its image "
            f"model decays at T30 = {f_lo + rt60:.3g} s even with walls that absorb nothing"
        )
    return float(brentq(miss, lo, hi, xtol=1e-5, rtol=1e-6))


#: Late energy fit (:func:`late_energy_fit`): source-receiver distances (m) of its pairs,
#: clipped to the room, and the height differences (m) of its coherence profile.
_LATE_DISTANCES = (0.5, 1.0, 1.6, 2.4, 3.4, 4.6, 6.0)
_LATE_DZ = (0.0, 0.002, 0.004, 0.007, 0.012, 0.02)


@dataclass(frozen=True)
class LateFit:
    """The late (order > ``max_order``) energy of a zone's full image lattice against the
    pose (:func:`late_energy_fit`): ``exp(log_a + slope r) * (1 + gain tri(dz / width))``
    for source-receiver distance ``r`` (m, clipped to ``r_max``) and source-minus-receiver
    height ``dz`` (m), ``tri(x) = max(0, 1 - |x|)``."""

    log_a: float
    slope: float
    r_max: float
    gain: float
    width: float

    def energy(self, r: float, dz: float) -> float:
        """The fitted late energy (pyroomacoustics' ``damping / r`` convention)."""
        tri = max(0.0, 1.0 - abs(dz) / self.width) if self.width > 0 else 0.0
        return math.exp(self.log_a + self.slope * min(r, self.r_max)) * (1.0 + self.gain * tri)


def _axis_images(p: float, q: float, L: float, r_max: float):
    """One axis of the lattice: cells (image s = +1: cell 2n; s = -1: cell 2n - 1),
    offsets ``image - receiver`` and the reflection counts on the low and high walls."""
    n_max = int(math.ceil(r_max / (2.0 * L))) + 1
    n = np.arange(-n_max, n_max + 1)
    cells = np.concatenate([2 * n, 2 * n - 1])
    d = np.concatenate([p + 2.0 * n * L - q, -p + 2.0 * n * L - q])
    keep = np.abs(d) <= r_max
    cells, d = cells[keep], d[keep]
    a_abs = np.abs(cells)
    first, second = (a_abs + 1) // 2, a_abs // 2
    high = np.where(cells > 0, first, second)
    low = np.where(cells > 0, second, first)
    return cells, d, low, high


def _late_pair(p, q, L, r_max, logb, air, max_order, c, fs, dzs, coherence, kernel):
    """Late energy of one source-receiver pair (incoherent) and the gain of its coherent
    floor-ceiling partners (z cells ``2n`` and ``-2n``, which coincide at equal heights)
    for each height difference in ``dzs`` (the source raised by it)."""
    cx, dx, lx, hx = _axis_images(p[0], q[0], L[0], r_max)
    cy, dy, ly, hy = _axis_images(p[1], q[1], L[1], r_max)
    rho2 = dx[:, None] ** 2 + dy[None, :] ** 2
    ix, iy = np.nonzero(rho2 <= r_max**2)
    rho2 = rho2[ix, iy]
    order_xy = np.abs(cx[ix]) + np.abs(cy[iy])
    log_xy = (lx[ix] * logb[0] + hx[ix] * logb[1] + ly[iy] * logb[2] + hy[iy] * logb[3])
    n_z = int(math.ceil(r_max / (2.0 * L[2]))) + 1
    nz = np.arange(-n_z, n_z + 1)
    gains = []
    inc = 0.0
    for k, dz in enumerate(dzs):
        pz = p[2] + dz
        # every z cell; the even ones (2n) first, in order of n, so partners are mirrored
        d_even = pz + 2.0 * nz * L[2] - q[2]
        d_odd = -pz + 2.0 * nz * L[2] - q[2]
        cells = np.concatenate([2 * nz, 2 * nz - 1])
        d_z = np.concatenate([d_even, d_odd])
        a_abs = np.abs(cells)
        first, second = (a_abs + 1) // 2, a_abs // 2
        hz = np.where(cells > 0, first, second)
        lz = np.where(cells > 0, second, first)
        log_z = lz * logb[4] + hz * logb[5]
        r2 = rho2[:, None] + d_z[None, :] ** 2
        r = np.sqrt(np.maximum(r2, 1e-6))
        late = (order_xy[:, None] + a_abs[None, :]) > max_order
        ok = late & (r <= r_max)
        e = np.where(ok, np.exp(log_xy[:, None] + log_z[None, :]) / r2, 0.0)
        e = e * _air_factor(r, air, fs)
        if k == 0:
            inc = float(np.sum(e)) * kernel
        m = nz.size
        pos = nz > 0  # partners: column n and column -n of the even cells
        i_plus = np.nonzero(pos)[0]
        i_minus = m - 1 - i_plus  # nz is symmetric: nz[m - 1 - i] = -nz[i]
        delta = np.abs(r[:, i_plus] - r[:, i_minus]) * (fs / c)
        rho = np.interp(delta, np.arange(coherence.size) * _COH_STEP, coherence, right=0.0)
        cross = 2.0 * np.sum(np.sqrt(e[:, i_plus] * e[:, i_minus]) * rho)
        gains.append(float(cross) / max(inc, 1e-300))
    return inc, gains


_COH_STEP = 1.0 / 16.0  # the kernel coherence table's spacing (rir.COHERENCE_STEP)


def _air_factor(r: np.ndarray, air, fs: int) -> np.ndarray | float:
    if isinstance(air, bool | np.bool_):
        if not air:
            return 1.0
        r_tab, g_tab = air_gain_table(fs)
        return np.interp(r, r_tab, g_tab)
    return np.exp(-float(air) * r)


def late_energy_fit(
    size: tuple[float, float, float],
    wall_absorption: tuple[float, ...],
    max_order: int,
    rt60: float,
    coherence: np.ndarray,
    kernel_energy: float,
    air: bool | float = True,
    c: float = 343.0,
    fs: int = SAMPLE_RATE,
) -> LateFit | None:
    """Fit the late energy of the full image lattice (reflection order above
    ``max_order``, air included as in :func:`ism_energy_envelope`) against the pose.

    Pairs at distances :data:`_LATE_DISTANCES` (those that fit in the room) about the
    room's centre, at equal heights; ``ln E`` is fitted by a line in ``r`` (least
    squares).  At equal heights the floor-ceiling images of cells ``2n`` and ``-2n``
    coincide and add as amplitudes (``coherence``: the fractional-delay kernel's
    cross-energy table, spacing 1/16 sample); their gain is measured at the height
    differences :data:`_LATE_DZ` and summarised by a triangle of the same area.  The
    lattice is summed to ``0.5 rt60 + 2 max(size) / c`` (the late energy left beyond is
    below 0.1 %).  None when the lattice is too large to enumerate (:data:`MAX_IMAGES`).
    """
    L = np.asarray(size, dtype=np.float64)
    t_max = 0.5 * float(rt60) + 2.0 * float(np.max(L)) / c
    r_max = c * t_max
    per_pair = 4.0 / 3.0 * math.pi * r_max**3 / float(np.prod(L))
    dists = [r for r in _LATE_DISTANCES if r <= 0.8 * math.hypot(L[0], L[1])]
    if per_pair * len(dists) > MAX_IMAGES or len(dists) < 2:
        return None
    with np.errstate(divide="ignore"):
        logb = np.log(np.maximum(1.0 - np.asarray(wall_absorption, dtype=np.float64), 1e-300))
    centre = 0.5 * L
    height = min(0.4, 0.5 * L[2])
    log_e, gains = [], []
    for k, r in enumerate(dists):
        ang = 0.7 + 2.4 * k  # directions spread over the plane
        u = np.array([math.cos(ang), math.sin(ang)])
        src = np.array([*np.clip(centre[:2] + 0.5 * r * u, 0.2, L[:2] - 0.2), height])
        rec = np.array([*np.clip(centre[:2] - 0.5 * r * u, 0.2, L[:2] - 0.2), height])
        r_true = float(np.linalg.norm(src - rec))
        dzs = _LATE_DZ if k == 0 else _LATE_DZ[:1]
        inc, g = _late_pair(src, rec, L, r_max, logb, air, max_order, c, fs, dzs, coherence,
                            kernel_energy)  # fmt: skip
        log_e.append((r_true, math.log(inc)))
        gains.append(g)
    rs = np.array([x[0] for x in log_e])
    slope, log_a = np.polyfit(rs, np.array([x[1] for x in log_e]), 1)
    g0 = float(np.mean([g[0] for g in gains]))
    profile = np.mean([g for g in gains if len(g) == len(_LATE_DZ)], axis=0)
    area = float(np.trapezoid(profile, _LATE_DZ))
    width = 2.0 * area / float(profile[0]) if profile[0] > 0 else 0.0
    return LateFit(float(log_a), float(slope), float(rs.max()), g0, float(width))
