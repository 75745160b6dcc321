"""Compiled kernels of the batched world (numba, parallel over robots).

The full model calls the energy engine's own per-pose kernel
(:func:`auralservo.acoustics._energy_kernels.zone_stats_into`, the body of ``zone_stats``)
once per robot, in chunks of :data:`CHUNK` robots (one scratch allocation per chunk;
:func:`run` parallel over chunks, :func:`run_serial` on the calling thread for one
thread), on the engine's packed arrays of the robot's room: the image table, the tail's
lag-weighted density, the bin lag weights, the air table and the kernel-coherence table
are shared by every robot in a room (one copy per room, indexed through offsets), only
the ``N_PAR`` scalar parameters are per robot (its noise floor). So the physics has one
source of truth: the engine's kernel.

Around it, the per-robot scalar code is written once here: the unicycle's exact arc
(:class:`~auralservo.simulation.robot.Unicycle`), the microphone positions, the wall check
of the scenario's workspace, and the engine's draw (gamma marginals by Wilson-Hilferty,
joined by a Gaussian copula: ``EnergyEngine._draw``), fed with each robot's own normal
deviates.

The fast mode's step is :mod:`._fast_step`; here are its room tables (the fitted
kernel-energy and air polynomials, the fixed floor/ceiling pairs :func:`vertical_pairs`,
the padded image rows :func:`pad_rows`) and the per-robot forms of its relative
covariance (:func:`_relative`), draw (:func:`_draw_fast`) and unicycle
(:func:`_move_fast`, two transcendental calls instead of seven), which the step is
tested against.
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import numpy as np
from numba import njit, prange

from ..acoustics import _energy_kernels as ek

# status codes of a robot after a step
RUNNING = 0
COLLISION = 1
TIMEOUT = 2

_P_SPM, _P_DELAY, _P_NEARLY, _P_MIND2 = ek.P_SPM, ek.P_DELAY, ek.P_NEARLY, ek.P_MIND2
_P_ETAIL, _P_NOISE, _P_OUTREF = ek.P_ETAIL, ek.P_NOISE, ek.P_OUTREF
_P_SIGNAL, _P_TAILSCALE, _P_MODE, _P_P = ek.P_SIGNAL, ek.P_TAILSCALE, ek.P_MODE, ek.P_P
_P_SELF, _P_GAIN = ek.P_SELF, ek.P_GAIN
_BIN = ek.BIN


#: Degree of the polynomial that stands for the fractional-delay kernel-energy table in
#: the fast mode (fitted to the engine's table: within 4e-5 of its linear interpolation).
KERNEL_DEGREE = 6
#: Degree of the polynomial in path length that stands for a room's air table in the fast
#: mode: within 0.45 % of its linear interpolation in the built-in rooms, 0.19 % within
#: 20 m (0.02 and 0.008 dB; degree 5 was within 0.004 %, but each degree costs a
#: multiply-add per image path, about 8 % of the image sum).
AIR_DEGREE = 3
#: Two images are a coherent pair of the fast mode when they share their horizontal
#: mirror part and their vertical path parts differ by less than this (m), at the room's
#: source and microphone heights: the floor/ceiling images that coincide in pairs.
PAIR_TOLERANCE = 0.05


def kernel_polynomial(kern: np.ndarray) -> np.ndarray:
    """Power-series coefficients in ``x = 2 frac - 1`` (highest first, for Horner) fitted
    to the piecewise-linear kernel-energy table ``kern`` ((2, k): grid, values)."""
    f = np.linspace(0.0, 1.0, 20001)
    ref = np.interp(f, kern[0], kern[1])
    cheb = np.polynomial.chebyshev.chebfit(2.0 * f - 1.0, ref, KERNEL_DEGREE)
    return np.ascontiguousarray(np.polynomial.chebyshev.cheb2poly(cheb)[::-1])


def air_polynomial(air: np.ndarray, spacing: float) -> tuple[np.ndarray, float]:
    """Power-series coefficients in ``y = 2 d / d_max - 1`` (highest first; ``y`` held at
    1 beyond ``d_max``, as the table is held at its last value) fitted to the piecewise-
    linear air table ``air`` (spacing ``spacing`` m from 0 m), and ``d_max``."""
    d_max = (air.size - 1) * spacing
    d = np.linspace(0.0, d_max, 20001)
    ref = np.interp(d, np.arange(air.size) * spacing, air)
    cheb = np.polynomial.chebyshev.chebfit(2.0 * d / d_max - 1.0, ref, AIR_DEGREE)
    return np.ascontiguousarray(np.polynomial.chebyshev.cheb2poly(cheb)[::-1]), float(d_max)


def vertical_pairs(imt: np.ndarray, source_z: float, mic_z: float) -> np.ndarray:
    """The fast mode's coherent pairs of a room, (2, k) image indices ``i < j``: images
    with the same horizontal mirror part (signs and offsets in x and y) whose vertical
    path parts ``|mic_z - z_image|`` differ by less than :data:`PAIR_TOLERANCE` (``imt``:
    the image table transposed, (7, n); image 0 is the direct path)."""
    key = np.round(imt[[0, 1, 3, 4]].T, 9)
    dz = np.abs(mic_z - (imt[2] * source_z + imt[5]))
    pairs = [(i, j) for i in range(imt.shape[1]) for j in range(i + 1, imt.shape[1])
             if (key[i] == key[j]).all() and abs(dz[i] - dz[j]) < PAIR_TOLERANCE]  # fmt: skip
    return np.ascontiguousarray(np.array(pairs, dtype=np.int64).reshape(-1, 2).T)


#: The fast mode's image sum runs in vectors of this many single-precision lanes (AVX2);
#: :func:`pad_rows` makes the images a multiple of it, so no scalar remainder is left.
LANES = 8
#: Where the padding images lie (m, x offset of the first; each next one this much further):
#: far from any room, so that no two of them are alike and none forms a coherent pair.
PAD_OFFSET = 1000.0


def pad_rows(imt: np.ndarray, lanes: int = LANES) -> np.ndarray:
    """The image rows ``imt`` ((7, n): image 0 the direct path, then the reflections),
    with zero-damping columns appended until the images (the direct path included) are a
    multiple of ``lanes``: their energy is exactly zero, so the sums are unchanged (but
    for the order of the additions), and the fast step's image loop
    (:func:`._fast_step._image_rows`, from image 0) runs in whole vectors. Each pad has a
    distinct offset far outside the room, so :func:`vertical_pairs` never pairs them."""
    k = (-imt.shape[1]) % lanes
    pad = np.zeros((imt.shape[0], k), dtype=imt.dtype)
    pad[3] = PAD_OFFSET * (1.0 + np.arange(k))
    pad[4] = PAD_OFFSET
    pad[5] = PAD_OFFSET
    return np.ascontiguousarray(np.concatenate([imt, pad], axis=1))


@njit(cache=True, nogil=True, inline="always")
def _relative(tab, share):  # pragma: no cover - compiled
    """The relative covariance (3 values) at this direct share, interpolated linearly in
    the table ``tab`` ((K, 4): share ascending, then var_l/m_l^2, cov/(m_l m_r),
    var_r/m_r^2), held at its ends."""
    k = tab.shape[0]
    if share <= tab[0, 0]:
        return tab[0, 1], tab[0, 2], tab[0, 3]
    if share >= tab[k - 1, 0]:
        return tab[k - 1, 1], tab[k - 1, 2], tab[k - 1, 3]
    j = 0
    while tab[j + 1, 0] < share:
        j += 1
    span = tab[j + 1, 0] - tab[j, 0]
    w = (share - tab[j, 0]) / span if span > 0.0 else 0.0
    return ((1.0 - w) * tab[j, 1] + w * tab[j + 1, 1], (1.0 - w) * tab[j, 2] + w * tab[j + 1, 2],
            (1.0 - w) * tab[j, 3] + w * tab[j + 1, 3])  # fmt: skip


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _draw(m0, m1, c00, c01, c11, g0, g1):  # pragma: no cover - compiled
    """``EnergyEngine._draw`` with the deviates given: gamma-like marginals, correlated."""
    b0, b1 = _draw_bases(m0, m1, c00, c01, c11, g0, g1)
    return m0 * b0**3.0, m1 * b1**3.0


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _draw_fast(m0, m1, c00, c01, c11, g0, g1):  # pragma: no cover - compiled
    """:func:`_draw` with the cubes as two multiplications (the fast mode): ``pow`` costs
    about 19 ns a call; the energies agree with :func:`_draw`'s to rounding (1e-16)."""
    b0, b1 = _draw_bases(m0, m1, c00, c01, c11, g0, g1)
    return m0 * (b0 * b0 * b0), m1 * (b1 * b1 * b1)


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _draw_bases(m0, m1, c00, c01, c11, g0, g1):  # pragma: no cover - compiled
    """The bases of :func:`_draw`'s Wilson-Hilferty cubes, clipped at zero."""
    v0 = max(c00, 1e-300)
    v1 = max(c11, 1e-300)
    rho = min(max(c01 / math.sqrt(v0 * v1), -0.999), 0.999)
    a0 = 1.0 / (9.0 * max(m0 * m0 / v0, 1.0))
    a1 = 1.0 / (9.0 * max(m1 * m1 / v1, 1.0))
    z1 = rho * g0 + math.sqrt(1.0 - rho * rho) * g1
    b0 = max(1.0 - a0 + g0 * math.sqrt(a0), 0.0)
    b1 = max(1.0 - a1 + z1 * math.sqrt(a1), 0.0)
    return b0, b1


@njit(cache=True, nogil=True)
def all_finite(a):  # pragma: no cover - compiled
    """Whether every value of the 2-D array ``a`` is finite (one call, no temporaries)."""
    for i in range(a.shape[0]):
        for j in range(a.shape[1]):
            if not math.isfinite(a[i, j]):
                return False
    return True


@njit(cache=True, nogil=True)
def max_int(a):  # pragma: no cover - compiled
    """The largest value of the 1-D array ``a`` of non-negative integers (-1 if empty)."""
    m = -1
    for i in range(a.shape[0]):
        m = max(m, a[i])
    return m


@njit(cache=True, nogil=True)
def _clear(x, y, box, ring):  # pragma: no cover - compiled
    """The workspace test of ``experiments.build._inside_zones`` for one zone."""
    if box[0] <= x <= box[2] and box[1] <= y <= box[3]:
        return True
    lo_x, lo_y, hi_x, hi_y = box[4], box[5], box[6], box[7]
    for k in range(ring.shape[0]):
        px = x + ring[k, 0]
        py = y + ring[k, 1]
        if not (px >= lo_x and py >= lo_y and px <= hi_x and py <= hi_y):
            return False
    return True


@njit(cache=True, nogil=True, error_model="numpy")
def _mics(x, y, theta, offset, spacing, height):  # pragma: no cover - compiled
    """``Unicycle.microphones_xyz``: (left x, y, z, right x, y, z)."""
    c = math.cos(theta)
    s = math.sin(theta)
    mx = x + offset * c
    my = y + offset * s
    hx = -0.5 * spacing * s
    hy = 0.5 * spacing * c
    return mx + hx, my + hy, height, mx - hx, my - hy, height


#: Robots per scratch allocation in the parallel loops (one allocation per chunk).
CHUNK = 64


@njit(cache=True, nogil=True)
def _scratch(img_off, wbv_off):  # pragma: no cover - compiled
    """Float and int64 scratch large enough for any room's full kernel."""
    nb = 0
    n_img = 0
    for r in range(wbv_off.size - 1):
        nb = max(nb, wbv_off[r + 1] - wbv_off[r])
        n_img = max(n_img, img_off[r + 1] - img_off[r])
    nf, ni = ek.scratch_sizes(n_img, nb)
    return np.empty(nf), np.empty(ni, dtype=np.int64)


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _heard(i, stats, normals, cursor, energies):  # pragma: no cover - compiled
    """Robot ``i``'s window: one draw from its statistics ``stats[i]``."""
    c = cursor[i]
    st = stats[i]
    e0, e1 = _draw(st[0], st[1], st[2], st[3], st[4], normals[i, c], normals[i, c + 1])
    energies[i, 0] = e0
    energies[i, 1] = e1
    cursor[i] = c + 2


@njit(cache=True, nogil=True, error_model="numpy", _nrt=False)
def _hear(i, m, source, fxy, par, air, coh, img, g, wbv, kern, normals, cursor, stats, energies,
          fs, iscr, order):  # fmt: skip  # pragma: no cover - compiled
    """Robot ``i`` hears one window with its microphones at ``m`` (:func:`_mics`; full
    model), on its room's tables ``air``, ``img``, ``g``, ``wbv``: statistics, then one
    draw. ``fxy[i]``: the cosine and sine of its source's heading; ``order[i]``: its
    arrival-order cache (``ek.coherent_sums``), kept from its last window."""
    status = ek.zone_stats_into(source[i, 0], source[i, 1], source[i, 2], m[0], m[1], m[2], m[3],
                                m[4], m[5], fxy[i, 0], fxy[i, 1], 0.0, par[i], air, coh, img, g,
                                wbv, kern, stats[i], fs, iscr, order[i])  # fmt: skip
    if status != ek.OK:
        energies[i, 0] = np.nan
        energies[i, 1] = np.nan
        return
    _heard(i, stats, normals, cursor, energies)


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _silent(i, m, source, par, quiet, qnormals, qcursor, stats, energies
            ):  # fmt: skip  # pragma: no cover - compiled
    """Robot ``i`` hears one window of a gated source's silence (``source.gate``): the
    statistics ``quiet[i]`` (the ambient noise alone: the engine's at zero source power,
    which do not depend on the pose), one draw from its silence's own deviates
    ``qnormals`` (``GatedListener``: a stream apart from the source's). NaN if a
    microphone at ``m`` is outside the zone, as :func:`_hear`."""
    inside = ek.zone_geometry(source[i, 0], source[i, 1], source[i, 2], m[0], m[1], m[2], m[3],
                              m[4], m[5], par[i])[0]  # fmt: skip
    if not inside:
        energies[i, 0] = np.nan
        energies[i, 1] = np.nan
        return
    for v in range(5):
        stats[i, v] = quiet[i, v]
    _heard(i, stats, qnormals, qcursor, energies)


@njit(cache=True, nogil=True, inline="always")
def _follow(i, steps, path, source, fxy):  # pragma: no cover - compiled
    """A moving source: robot ``i``'s source where ``path`` puts it at the robot's step
    (``path[k]``: x, y and the cosine and sine of the heading at time k dt)."""
    k = steps[i]
    source[i, 0] = path[k, 0]
    source[i, 1] = path[k, 1]
    fxy[i, 0] = path[k, 2]
    fxy[i, 1] = path[k, 3]


@njit(cache=True, nogil=True, inline="always")
def _walls(i, x, y, m, box, ring, room, energies, status):  # pragma: no cover - compiled
    """Whether robot ``i`` (axle at ``x, y``, microphones ``m``: :func:`_mics`) is inside
    its room's workspace; if not, its energies are NaN and its status COLLISION."""
    b = box[room[i]]
    if _clear(x, y, b, ring) and _clear(m[0], m[1], b, ring) and _clear(m[3], m[4], b, ring):
        return True
    energies[i, 0] = np.nan
    energies[i, 1] = np.nan
    status[i] = COLLISION
    return False


@njit(cache=True, nogil=True, error_model="numpy", _nrt=False)
def _move(i, command, dt, steps, pose, geom, box, ring, room, energies, status
          ):  # fmt: skip  # pragma: no cover - compiled
    """Robot ``i`` moves along its arc: (False, and COLLISION) if it left the workspace,
    and its microphones (:func:`_mics`) at the new pose."""
    u = command[i, 0]
    omega = command[i, 1]
    x = pose[i, 0]
    y = pose[i, 1]
    theta = pose[i, 2]
    if abs(omega) < 1e-9:
        mid = theta + 0.5 * omega * dt
        x += u * dt * math.cos(mid)
        y += u * dt * math.sin(mid)
    else:
        rr = u / omega
        x += rr * (math.sin(theta + omega * dt) - math.sin(theta))
        y -= rr * (math.cos(theta + omega * dt) - math.cos(theta))
    theta = math.atan2(math.sin(theta + omega * dt), math.cos(theta + omega * dt))
    pose[i, 0] = x
    pose[i, 1] = y
    pose[i, 2] = theta
    steps[i] += 1
    m = _mics(x, y, theta, geom[0], geom[1], geom[2])
    return _walls(i, x, y, m, box, ring, room, energies, status), m


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _turn(a):  # pragma: no cover - compiled
    """(cos a, sin a): Taylor polynomials for |a| <= 0.5 rad (error below 1e-16), else libm."""
    if abs(a) > 0.5:
        return math.cos(a), math.sin(a)
    a2 = a * a
    c = 1.0 - a2 / 2.0 * (1.0 - a2 / 12.0 * (1.0 - a2 / 30.0 * (1.0 - a2 / 56.0 * (
        1.0 - a2 / 90.0 * (1.0 - a2 / 132.0 * (1.0 - a2 / 182.0))))))
    sn = a * (1.0 - a2 / 6.0 * (1.0 - a2 / 20.0 * (1.0 - a2 / 42.0 * (1.0 - a2 / 72.0 * (
        1.0 - a2 / 110.0 * (1.0 - a2 / 156.0 * (1.0 - a2 / 210.0)))))))
    return c, sn


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _move_fast(i, command, dt, steps, pose, geom, box, ring, room, energies, status
               ):  # fmt: skip  # pragma: no cover - compiled
    """:func:`_move` with fewer transcendental calls (the fast mode): the same arc, the
    turn's cosine and sine by :func:`_turn` and rotation, the heading wrapped by
    arithmetic; the pose agrees with :func:`_move`'s to rounding (about 1e-16 per step)."""
    u = command[i, 0]
    omega = command[i, 1]
    x = pose[i, 0]
    y = pose[i, 1]
    theta = pose[i, 2]
    c = math.cos(theta)
    s = math.sin(theta)
    a = omega * dt
    ca, sa = _turn(a)
    c1 = c * ca - s * sa  # cos(theta + a)
    s1 = s * ca + c * sa
    if abs(omega) < 1e-9:
        ch = 1.0 - a * a / 8.0  # the mid-heading's cosine and sine: a/2 is below 1e-9 rad
        sh = 0.5 * a
        x += u * dt * (c * ch - s * sh)
        y += u * dt * (s * ch + c * sh)
    else:
        rr = u / omega
        x += rr * (s1 - s)
        y -= rr * (c1 - c)
    theta += a
    theta -= 2.0 * math.pi * math.floor((theta + math.pi) / (2.0 * math.pi))
    if theta == -math.pi:
        theta = math.pi  # atan2's range, (-pi, pi]
    pose[i, 0] = x
    pose[i, 1] = y
    pose[i, 2] = theta
    steps[i] += 1
    off = geom[0]
    mx = x + off * c1
    my = y + off * s1
    hx = -0.5 * geom[1] * s1
    hy = 0.5 * geom[1] * c1
    m = (mx + hx, my + hy, geom[2], mx - hx, my - hy, geom[2])
    return _walls(i, x, y, m, box, ring, room, energies, status), m


@njit(cache=True, nogil=True, error_model="numpy")
def _chunk(
    ch, n, which, moving, command, dt, limit, steps, pose, source, fxy, path, sounding, quiet,
    qnormals, qcursor, geom, box, ring, room, par, img_all, img_off, g_all, g_off, wbv_all,
    wbv_off, air_all, air_off, coh, kern, order, normals, cursor, stats, energies, status,
):  # fmt: skip  # pragma: no cover - compiled
    """Chunk ``ch`` of :data:`CHUNK` robots (full model): each moves (if ``moving``) and
    hears; ``which`` (when not ``moving``): the robots to hear, ``n`` of them. A non-empty
    ``path`` moves each robot's source with its step (:func:`_follow`); a non-empty
    ``sounding`` gates it: at a step ``k`` where ``sounding[k]`` is 0 the robot hears the
    silence (:func:`_silent`)."""
    fs, iscr = _scratch(img_off, wbv_off)
    # the room's tables, sliced again only when the next robot's room differs (a slice is
    # a new array: its reference count taken and dropped)
    r = room[which[ch * CHUNK] if not moving else ch * CHUNK]
    air = air_all[air_off[r] : air_off[r + 1]]
    img = img_all[img_off[r] : img_off[r + 1]]
    g = g_all[g_off[r] : g_off[r + 1]]
    wbv = wbv_all[wbv_off[r] : wbv_off[r + 1]]
    follows = path.shape[0] > 0
    gated = sounding.shape[0] > 0
    for k in range(ch * CHUNK, min(n, (ch + 1) * CHUNK)):
        if moving:
            i = k
            if status[i] != RUNNING:
                continue  # an episode that ended: left as it is until it is reset
            ok, m = _move(i, command, dt, steps, pose, geom, box, ring, room, energies, status)
            if follows:  # before the wall check: a robot in a wall still has its truth
                _follow(i, steps, path, source, fxy)
            if not ok:
                continue
        else:
            i = which[k]
            m = _mics(pose[i, 0], pose[i, 1], pose[i, 2], geom[0], geom[1], geom[2])
        if room[i] != r:
            r = room[i]
            air = air_all[air_off[r] : air_off[r + 1]]
            img = img_all[img_off[r] : img_off[r + 1]]
            g = g_all[g_off[r] : g_off[r + 1]]
            wbv = wbv_all[wbv_off[r] : wbv_off[r + 1]]
        if gated and sounding[steps[i]] == 0:
            _silent(i, m, source, par, quiet, qnormals, qcursor, stats, energies)
        else:
            _hear(i, m, source, fxy, par, air, coh, img, g, wbv, kern, normals, cursor, stats,
                  energies, fs, iscr, order)  # fmt: skip
        if moving:
            status[i] = TIMEOUT if steps[i] >= limit else RUNNING


@njit(cache=True, parallel=True, nogil=True, error_model="numpy")
def run(
    n, which, moving, command, dt, limit, steps, pose, source, fxy, path, sounding, quiet,
    qnormals, qcursor, geom, box, ring, room, par, img_all, img_off, g_all, g_off, wbv_all,
    wbv_off, air_all, air_off, coh, kern, order, normals, cursor, stats, energies, status,
):  # fmt: skip  # pragma: no cover - compiled
    """One control period for every robot (full model; ``moving``), or the first window
    of the robots ``which`` (after a reset), in chunks of :data:`CHUNK` over the threads.

    Moving: robots whose ``status`` is not RUNNING are skipped; ``status`` gets RUNNING,
    COLLISION (the pose left the workspace: energies NaN, no draw) or TIMEOUT (``steps``
    reached ``limit``); ``steps`` counts each robot's steps. ``path`` (``limit + 1`` rows,
    or none for static sources): a moving source's place at each step (:func:`_follow`).
    ``sounding`` (``limit + 1`` values, or none for a source that always sounds): whether a
    gated source sounds at each step; in its silences robot ``i``'s window is drawn from
    ``quiet[i]`` with its own deviates ``qnormals[i]`` from ``qcursor[i]`` (:func:`_silent`).
    ``geom`` is (offset D_x, spacing d, microphone height); ``box[room]`` the workspace of
    a room.
    """
    for ch in prange((n + CHUNK - 1) // CHUNK):
        _chunk(ch, n, which, moving, command, dt, limit, steps, pose, source, fxy, path,
               sounding, quiet, qnormals, qcursor, geom, box, ring, room, par, img_all, img_off,
               g_all, g_off, wbv_all, wbv_off, air_all, air_off, coh, kern, order, normals,
               cursor, stats, energies, status)  # fmt: skip


@njit(cache=True, nogil=True, error_model="numpy")
def run_serial(
    n, which, moving, command, dt, limit, steps, pose, source, fxy, path, sounding, quiet,
    qnormals, qcursor, geom, box, ring, room, par, img_all, img_off, g_all, g_off, wbv_all,
    wbv_off, air_all, air_off, coh, kern, order, normals, cursor, stats, energies, status,
):  # fmt: skip  # pragma: no cover - compiled
    """:func:`run` on the calling thread (one thread: no hand-over to a worker)."""
    for ch in range((n + CHUNK - 1) // CHUNK):
        _chunk(ch, n, which, moving, command, dt, limit, steps, pose, source, fxy, path,
               sounding, quiet, qnormals, qcursor, geom, box, ring, room, par, img_all, img_off,
               g_all, g_off, wbv_all, wbv_off, air_all, air_off, coh, kern, order, normals,
               cursor, stats, energies, status)  # fmt: skip


def _drop_stale_cache(*dispatchers) -> None:
    """Numba's disk cache checks the stamp of this file only, not that of the engine's
    kernel which these functions compile in: when ``_energy_kernels.py`` changes, drop
    their cached machine code, so that the batched world follows the engine's physics."""
    digest = hashlib.sha256(Path(ek.__file__).read_bytes()).hexdigest()
    for f in dispatchers:
        try:
            cf = f._cache._cache_file
            index = Path(cf._index_path)
            stem = cf._index_name[: -len(".nbi")]
        except AttributeError:  # pragma: no cover - another numba's cache layout
            return
        stamp = index.with_suffix(".engine")
        try:
            if stamp.read_text() == digest:
                continue
        except OSError:
            pass
        for path in index.parent.glob(stem + ".*"):
            path.unlink(missing_ok=True)
        try:
            stamp.write_text(digest)
        except OSError:  # pragma: no cover - a read-only cache: numba then does not write
            pass


_drop_stale_cache(_scratch, _follow, _walls, _heard, _hear, _silent, _move, _move_fast, _chunk,
                  run, run_serial)
