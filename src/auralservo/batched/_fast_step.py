"""The batched world's fast mode, stage by stage over chunks of robots (numba).

The model (the world's module doc): the image part of the mean energies from the
engine's images and air absorption (:func:`_means` at one pose, :func:`_parts` its image
part), of the coherent pairs only the room's fixed floor/ceiling pairs
(:func:`._kernels.vertical_pairs`); the image part but the direct path (the reflections
and the pairs) sampled per episode on a grid of the room's floor plan
(:func:`reflection_grid` whole, :func:`_fill_cells` a cell when a microphone first enters
it) and interpolated bilinearly at each step; the direct path and the tail's scale per
pose; the covariance relative to the mean interpolated in the direct path's share from a
per-episode table (:func:`share_table`); the engine's draw.

:func:`run_fast` (parallel over chunks) and :func:`run_fast_serial` (the calling thread)
run it. Each chunk of :data:`._kernels.CHUNK` robots runs its stages one after the
other, each a loop over the chunk's robots that indexes the whole arrays (no per-robot
views, which cost a reference count's increment and decrement, calls into numba's
runtime); the per-robot forms in :mod:`._kernels` (:func:`._kernels._move_fast`,
:func:`._kernels._relative`, :func:`._kernels._draw_fast`) are what they are tested
against:

1. the unicycle (:func:`_move_chunk`): the arc of :func:`._kernels._move` with no
   transcendental call: each robot's heading cosine and sine are kept in ``heading``
   and rotated by the turn (Taylor polynomials, :func:`._kernels._turn`; libm beyond
   0.5 rad, in a separate loop), renormalised each step; the walls' inner-box test is
   branch-free, the margin ring checked only near a wall;
2. the hearing: :func:`_hear_gather` (the grids' values, in a loop of their own so that
   their cache misses overlap, then each robot's inputs into one flat scratch), then
   :func:`_hear_means`, one elementwise pass over the chunk that the compiler vectorizes:
   the direct paths (:func:`_direct_path`: the air table as a polynomial of degree
   :data:`._kernels.AIR_DEGREE`, the kernel energy as a polynomial in the fractional
   delay), the tail's scale (its exponential :func:`_exp_near0`), the means and the direct
   share. :func:`step_means` is the same for one pose;
3. the relative covariance (a branch-free search of the table) and the draw.

The grid's nodes come from :func:`_parts`: one single-precision loop over the images that
the compiler vectorizes (:func:`_image_rows`), the reciprocal square root's estimate and a
Newton step instead of a square root and a division, the kernel energy only on the direct
path and the coherent pairs' times: the reflections take its mean (:func:`kernel_mean`),
as their fractional delays are spread over [0, 1).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ..acoustics import _energy_kernels as ek
from . import _kernels as bk

RUNNING, COLLISION, TIMEOUT = bk.RUNNING, bk.COLLISION, bk.TIMEOUT
CHUNK = bk.CHUNK

#: The image sum's floating-point licence: reassociated sums and fused multiply-adds (so
#: it vectorizes), and approximate reciprocals and square roots (the reciprocal square
#: root's and reciprocal's estimates refined by one Newton step: about 2e-7 relative).
ROWS_MATH = {"reassoc", "contract", "arcp", "afn"}

#: The turn's Taylor coefficients, cos a = sum _COS[k] a^2k, sin a = a sum _SIN[k] a^2k, up
#: to a^14 and a^15 (for |a| <= 0.5 rad the next terms are below 1e-16), as
#: :func:`._kernels._turn`, with the factorials' reciprocals as constants (no division).
_COS = tuple((-1.0) ** k / math.factorial(2 * k) for k in range(7))
_SIN = tuple((-1.0) ** k / math.factorial(2 * k + 1) for k in range(7))
_C7 = -1.0 / math.factorial(14)
_S7 = -1.0 / math.factorial(15)
_INV_TWO_PI = 0.5 / math.pi

#: The fast mode's reflection grid's spacing (m), at most: each episode samples the image
#: part of its mean energy but the direct path (:func:`reflection_grid`) at the zone's
#: nodes this far apart, and each step interpolates it (:func:`_cell`, :func:`_blend`).
GRID_SPACING = 0.25

# a heard robot's flag in the chunk's scratch
_SKIP = 0.0
_HEARD = 1.0
_NEAR_WALL = 2.0


def kernel_mean(coef: np.ndarray) -> float:
    """The mean of the kernel-energy polynomial ``coef`` (highest power first, in
    ``x = 2 frac - 1``) over the fractional delays: what the fast mode's reflections
    take as their kernel energy (their fractional delays are spread over [0, 1))."""
    c = np.asarray(coef, dtype=float)[::-1]
    return float(sum(c[k] / (k + 1) for k in range(0, c.size, 2)))


@njit(cache=True, nogil=True, error_model="numpy", fastmath=ROWS_MATH, inline="always")
def _path(ax, ay, az, ix, iy, iz, ux, uy, dmp, min_d2, extra, inside, p, q, inv_dmax, b
          ):  # fmt: skip  # pragma: no cover - compiled
    """One image's energy at one microphone, without the source power and the kernel's,
    and its path length: ``inside`` (the source in the zone, ``extra`` = 0) spares the
    division (the reciprocal distance is then the reciprocal square root's)."""
    one = np.float32(1.0)
    two = np.float32(2.0)
    dx = ax - ix
    dy = ay - iy
    dz = az - iz
    d2 = max(dx * dx + dy * dy + dz * dz, min_d2)
    rg = one / np.sqrt(d2)
    if inside:
        dist = d2 * rg
        rd = rg
    else:
        dist = d2 * rg + extra
        rd = one / dist
    gain = p + q * ((dx * ux + dy * uy) * rg)
    y = min(two * dist * inv_dmax - one, one)
    ag = ((b[0] * y + b[1]) * y + b[2]) * y + b[3]  # AIR_DEGREE = 3
    return (dmp * ag) * (gain * gain) * (rd * rd), dist


@njit(cache=True, nogil=True, error_model="numpy", fastmath=ROWS_MATH, inline="always")
def _rows(j0, inside, cx, cy, cz, a0x, a0y, a0z, a1x, a1y, a1z, imt, r, extra, min_d2, spm, p, q,
          fx, fy, acoef, inv_dmax, wk):  # fmt: skip  # pragma: no cover - compiled
    """The loop of :func:`_image_rows` (``inside``: see :func:`_path`)."""
    f4 = np.float32
    cx, cy, cz, extra, min_d2, spm = f4(cx), f4(cy), f4(cz), f4(extra), f4(min_d2), f4(spm)
    a0x, a0y, a0z, a1x, a1y, a1z = f4(a0x), f4(a0y), f4(a0z), f4(a1x), f4(a1y), f4(a1z)
    p, q, fx, fy, inv_dmax = f4(p), f4(q), f4(fx), f4(fy), f4(inv_dmax)
    b = (acoef[r, 0], acoef[r, 1], acoef[r, 2], acoef[r, 3])
    n = imt.shape[2]
    acc0 = f4(0.0)
    acc1 = f4(0.0)
    for j in range(j0, n):
        sx = imt[r, 0, j]
        sy = imt[r, 1, j]
        sz = imt[r, 2, j]
        ix = sx * cx + imt[r, 3, j]
        iy = sy * cy + imt[r, 4, j]
        iz = sz * cz + imt[r, 5, j]
        ux = sx * fx
        uy = sy * fy
        dmp = imt[r, 6, j]
        amp2, dist = _path(a0x, a0y, a0z, ix, iy, iz, ux, uy, dmp, min_d2, extra, inside, p, q,
                           inv_dmax, b)  # fmt: skip
        acc0 += amp2
        wk[0, j] = amp2
        wk[1, j] = dist * spm
        amp2, dist = _path(a1x, a1y, a1z, ix, iy, iz, ux, uy, dmp, min_d2, extra, inside, p, q,
                           inv_dmax, b)  # fmt: skip
        acc1 += amp2
        wk[2, j] = amp2
        wk[3, j] = dist * spm
    return float(acc0), float(acc1)


@njit(cache=True, nogil=True, error_model="numpy", fastmath=ROWS_MATH)
def _image_rows(j0, cx, cy, cz, a0x, a0y, a0z, a1x, a1y, a1z, imt, r, extra, min_d2, spm, p, q,
                fx, fy, acoef, inv_dmax, wk):  # fmt: skip  # pragma: no cover - compiled
    """Both microphones' sums over the images ``j0..n-1`` of room ``r`` of the energy
    without the source power and the kernel's, ``dmp air(d) (p + q cos)^2 / d^2`` for the
    path length ``d`` (``geo + extra``), in single precision: one branch-free loop over
    the image rows ``imt`` ((rooms, 7, n): signs, offsets, squared damping; float32) that
    the compiler vectorizes (``ROWS_MATH``), ``1 / sqrt`` by its estimate and a Newton
    step, no division when the source is in the zone (``extra`` = 0), the air table as
    the polynomial ``acoef[r]`` in ``y = min(2 d / d_max - 1, 1)``. The source's axis is
    horizontal, ``(fx, fy, 0)``; the gain's cosine is not clamped (it lies in [-1, 1]
    but for rounding). Each image's energy goes to ``wk[0, j]`` (left) and ``wk[2, j]``
    (right), its arrival time (samples) to ``wk[1, j]`` and ``wk[3, j]``, for the
    direct path and the coherent pairs. Omnidirectional: ``p = 1, q = 0``."""
    if extra == 0.0:
        return _rows(j0, True, cx, cy, cz, a0x, a0y, a0z, a1x, a1y, a1z, imt, r, extra, min_d2,
                     spm, p, q, fx, fy, acoef, inv_dmax, wk)  # fmt: skip
    return _rows(j0, False, cx, cy, cz, a0x, a0y, a0z, a1x, a1y, a1z, imt, r, extra, min_d2, spm,
                 p, q, fx, fy, acoef, inv_dmax, wk)  # fmt: skip


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _kernel_energy(t, coef):  # pragma: no cover - compiled
    """The kernel-energy polynomial ``coef`` at the arrival time ``t`` (samples)."""
    x = 2.0 * (t - math.floor(t)) - 1.0
    ke = coef[0]
    for c in range(1, coef.size):
        ke = ke * x + coef[c]
    return ke


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _direct(ax, ay, az, px, py, pz, imt, r, min_d2, spm, p, q, fx, fy, coef, acoef, inv_dmax
            ):  # fmt: skip  # pragma: no cover - compiled
    """The direct path at one microphone when it is not image 0 of the rows (a
    microphone near a wall, or the source outside the zone), in double precision:
    (energy, energy without the kernel's, arrival time in samples), without the source
    power."""
    dx = ax - px
    dy = ay - py
    dz = az - pz
    d2 = max(dx * dx + dy * dy + dz * dz, min_d2)
    geo = math.sqrt(d2)
    cos = (dx * (imt[r, 0, 0] * fx) + dy * (imt[r, 1, 0] * fy)) / geo
    cos = min(max(cos, -1.0), 1.0)
    gain = abs(p + q * cos)
    y = min(2.0 * geo * inv_dmax - 1.0, 1.0)
    ag = acoef[r, 0]
    for c in range(1, acoef.shape[1]):
        ag = ag * y + acoef[r, c]
    amp2 = (imt[r, 6, 0] / d2) * ag * (gain * gain)
    t = geo * spm
    return _kernel_energy(t, coef) * amp2, amp2, t


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _pair_sum(wk, row, pairs, r, npair, coh, inv_dx, span):  # pragma: no cover - compiled
    """``sum a_i a_j rho(|t_i - t_j|)`` over room ``r``'s first ``npair`` pairs of
    ``pairs`` ((rooms, 2, k)), from the energies ``wk[row]`` (``a = sqrt``) and times
    ``wk[row + 1]``; the engine's coherence table ``coh``."""
    top = coh.size - 1.0
    total = 0.0
    for k in range(npair):
        i = pairs[r, 0, k]
        j = pairs[r, 1, k]
        dt = abs(float(wk[row + 1, i]) - float(wk[row + 1, j]))
        u = min(dt * inv_dx, top)
        k_c = min(int(u), coh.size - 2)
        w_c = u - k_c
        rho = (1.0 - w_c) * coh[k_c] + w_c * coh[k_c + 1]
        term = math.sqrt(float(wk[row, i]) * float(wk[row, j])) * rho
        total += term if dt <= span else 0.0
    return total


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _parts(sx, sy, sz, m0x, m0y, m0z, m1x, m1y, m1z, fx, fy, par, r, acoef, inv_dmax, coh, imt,
           pairs, npair, coef, kbar, wk):  # fmt: skip  # pragma: no cover - compiled
    """The image part of :func:`_means` at the microphones ``m0``, ``m1``, without the
    source power: ``(status, d0, d1, rest0, rest1, extra, px, py, pz, x0, y0, z0, x1, y1,
    z1)``, ``d`` the direct path's energy (with its kernel energy), ``rest`` the
    reflections' (at the kernel energy's mean ``kbar``) and twice the coherent pairs';
    then ``zone_geometry``'s extra path, zone-local source and microphones."""
    ok, x0, y0, z0, x1, y1, z1, r0x, r0y, r0z, r1x, r1y, r1z, px, py, pz, cx, cy, cz, extra = (
        ek.zone_geometry(sx, sy, sz, m0x, m0y, m0z, m1x, m1y, m1z, par)
    )
    if not ok:
        z = 0.0
        return ek.MIC_OUTSIDE, z, z, z, z, z, z, z, z, z, z, z, z, z, z
    spm = par[ek.P_SPM]
    min_d2 = par[ek.P_MIND2]
    cardioid = par[ek.P_MODE] == 1.0
    p = par[ek.P_P] if cardioid else 1.0
    q = 1.0 - p
    # the direct path is image 0 of the rows (signs +1, no offset) unless a microphone is
    # near a wall (its reflections heard from inside) or the source outside the zone
    simple = (extra == 0.0 and r0x == x0 and r0y == y0 and r0z == z0 and r1x == x1
              and r1y == y1 and r1z == z1)  # fmt: skip
    if simple:
        s0, s1 = _image_rows(0, cx, cy, cz, r0x, r0y, r0z, r1x, r1y, r1z, imt, r, extra, min_d2,
                             spm, p, q, fx, fy, acoef, inv_dmax, wk)  # fmt: skip
        a0 = float(wk[0, 0])
        a1 = float(wk[2, 0])
        d0 = _kernel_energy(float(wk[1, 0]), coef) * a0
        d1 = _kernel_energy(float(wk[3, 0]), coef) * a1
        r0 = kbar * (s0 - a0)
        r1 = kbar * (s1 - a1)
    else:
        d0, a2, t = _direct(x0, y0, z0, px, py, pz, imt, r, min_d2, spm, p, q, fx, fy, coef,
                            acoef, inv_dmax)  # fmt: skip
        wk[0, 0] = a2
        wk[1, 0] = t
        d1, a2, t = _direct(x1, y1, z1, px, py, pz, imt, r, min_d2, spm, p, q, fx, fy, coef,
                            acoef, inv_dmax)  # fmt: skip
        wk[2, 0] = a2
        wk[3, 0] = t
        s0, s1 = _image_rows(1, cx, cy, cz, r0x, r0y, r0z, r1x, r1y, r1z, imt, r, extra, min_d2,
                             spm, p, q, fx, fy, acoef, inv_dmax, wk)  # fmt: skip
        r0 = kbar * s0
        r1 = kbar * s1
    coh_dx = par[ek.P_COHDX]
    span = (coh.size - 1) * coh_dx
    inv_dx = 1.0 / coh_dx
    c0 = _pair_sum(wk, 0, pairs, r, npair, coh, inv_dx, span)
    c1 = _pair_sum(wk, 2, pairs, r, npair, coh, inv_dx, span)
    return (ek.OK, d0, d1, r0 + 2.0 * c0, r1 + 2.0 * c1, extra, px, py, pz, x0, y0, z0, x1, y1,
            z1)  # fmt: skip


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _finish(power, e_tail, noise, g1, d0, d1, rest0, rest1, out, o):  # pragma: no cover
    """The mean energies and the direct share from the image parts (:func:`_parts`), the
    tail's energy and the noise (ambient and self-noise), to ``out[o, 0:3]``; ``g1``: the
    right channel's gain."""
    e_img0 = power * (d0 + rest0)
    e_img1 = power * (d1 + rest1)
    out[o, 0] = (e_img0 + e_tail) + noise
    out[o, 1] = g1 * ((e_img1 + e_tail) + noise)
    out[o, 2] = power * (d0 + d1) / (e_img0 + e_img1 + 2.0 * (e_tail + noise))


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _means(sx, sy, sz, m0x, m0y, m0z, m1x, m1y, m1z, fx, fy, par, r, acoef, inv_dmax, coh, imt,
           pairs, npair, coef, kbar, out, o, wk):  # fmt: skip  # pragma: no cover - compiled
    """The per-pose mean energies (``out[o, 0:2]``) and the direct path's share of the
    energy (``out[o, 2]``) for the source at ``s`` facing ``(fx, fy, 0)`` and the
    microphones ``m0``, ``m1``: the mean part of ``_energy_kernels.zone_stats`` (tested
    against it), simplified (module doc); what the fast mode's reflection grid
    (:func:`reflection_grid`) samples. Room ``r`` of the stacked tables (``imt``
    (rooms, 7, n), ``acoef`` (rooms, AIR_DEGREE + 1), ``inv_dmax = 1 / d_max``,
    ``pairs`` (rooms, 2, k), ``npair`` of them the room's), ``coef`` the kernel-energy
    polynomial, ``kbar`` its mean; ``par``: the robot's scalars; ``wk``: (4, n) float32
    scratch. Returns ``zone_stats``'s status codes."""
    st, d0, d1, rest0, rest1, extra, px, py, pz, x0, y0, z0, x1, y1, z1 = _parts(
        sx, sy, sz, m0x, m0y, m0z, m1x, m1y, m1z, fx, fy, par, r, acoef, inv_dmax, coh, imt,
        pairs, npair, coef, kbar, wk)  # fmt: skip
    if st != ek.OK:
        return st
    tail_scale = ek.tail_scale_at(par, extra, px, py, pz, x0, y0, z0, x1, y1, z1)
    _finish(par[ek.P_SIGNAL], par[ek.P_ETAIL] * tail_scale, par[ek.P_NOISE] + par[ek.P_SELF],
            par[ek.P_GAIN], d0, d1, rest0, rest1, out, o)  # fmt: skip
    return ek.OK


@njit(cache=True, nogil=True, error_model="numpy")
def reflection_grid(src, fx, fy, height, par, r, acoef, inv_dmax, coh, imt, pairs, npair, coef,
                    kbar, nx, ny, out):  # fmt: skip  # pragma: no cover - compiled
    """One episode's reflection grid ``out`` (``ny * nx`` values, row-major in y): at the
    zone's ``nx x ny`` nodes (its corners included, spacing ``lx / (nx - 1)`` and
    ``ly / (ny - 1)``) at the microphones' ``height``, the image part of the fast mode's
    mean energy without the direct path and the source power (:func:`_parts`' ``rest``:
    the reflections and the coherent pairs), for the source at ``src`` facing
    ``(fx, fy, 0)``. Nodes are evaluated two at a time, as a pose's two microphones."""
    ox = par[ek.P_OX]
    oy = par[ek.P_OY]
    hx = par[ek.P_LX] / (nx - 1)
    hy = par[ek.P_LY] / (ny - 1)
    wk = np.empty((4, imt.shape[2]), dtype=np.float32)
    total = nx * ny
    for k in range(0, total, 2):
        k2 = min(k + 1, total - 1)
        ax = ox + (k % nx) * hx
        ay = oy + (k // nx) * hy
        bx = ox + (k2 % nx) * hx
        by = oy + (k2 // nx) * hy
        st, _, _, rest0, rest1, _, _, _, _, _, _, _, _, _, _ = _parts(
            src[0], src[1], src[2], ax, ay, height, bx, by, height, fx, fy, par, r, acoef,
            inv_dmax, coh, imt, pairs, npair, coef, kbar, wk)  # fmt: skip
        out[k] = rest0 if st == ek.OK else 0.0
        out[k2] = rest1 if st == ek.OK else 0.0


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _cell(x, y, inv_hx, inv_hy, nx, ny):  # pragma: no cover - compiled
    """The reflection grid's cell of the zone-local point ``(x, y)`` (clamped to the zone):
    its first node ``b`` (its others ``b + 1``, ``b + nx``, ``b + nx + 1``) and the
    point's bilinear weights ``(wx, wy)``."""
    u = min(max(x * inv_hx, 0.0), nx - 1.0)
    v = min(max(y * inv_hy, 0.0), ny - 1.0)
    jx = min(int(u), nx - 2)
    jy = min(int(v), ny - 2)
    return jy * nx + jx, u - jx, v - jy


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _blend(g00, g01, g10, g11, wx, wy):  # pragma: no cover - compiled
    """Bilinear interpolation in a cell of the reflection grid (:func:`_cell`)."""
    lo = (1.0 - wx) * g00 + wx * g01
    hi = (1.0 - wx) * g10 + wx * g11
    return (1.0 - wy) * lo + wy * hi


#: Length of :func:`_fill_cells`' integer scratch: the two cells' nodes and a partner.
N_TODO = 10


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _add_unsampled(grid, i, node, todo, n_todo):  # pragma: no cover - compiled
    """``todo[:n_todo]`` with robot ``i``'s ``node`` appended if it is not sampled yet (NaN)
    and not listed; returns the new count."""
    if grid[i, node] == grid[i, node]:
        return n_todo
    for k in range(n_todo):
        if todo[k] == node:
            return n_todo
    todo[n_todo] = node
    return n_todo + 1


@njit(cache=True, nogil=True, error_model="numpy")
def _fill_cells(grid, i, b0, b1, nx, ny, ginv, src, fx, fy, height, par, r, acoef, inv_dmax,
                coh, imt, pairs, npair, coef, kbar, wk, todo
                ):  # fmt: skip  # pragma: no cover - compiled
    """Robot ``i``'s reflection grid ``grid[i]``: the nodes of the cells ``b0`` and ``b1``
    (a pose's two microphones' cells) not sampled yet (NaN) are sampled, two at a time as a
    pose's two microphones (:func:`_parts`' ``rest`` at each node: :func:`reflection_grid`'s
    values to float32 rounding). An odd count takes a partner, an unsampled node of the
    ring around the cell ``b0``, so that no evaluation is spent twice on one node.
    Scratch: ``wk`` ((4, n) float32), ``todo`` (:data:`N_TODO` int64); nothing
    allocated."""
    n_todo = 0
    for b in (b0, b1):
        for node in (b, b + 1, b + nx, b + nx + 1):
            n_todo = _add_unsampled(grid, i, node, todo, n_todo)
    if n_todo == 0:
        return
    if n_todo % 2 == 1:  # a partner from the ring of nodes around the cell b0
        jx = b0 % nx
        jy = b0 // nx
        for dy in (0, 1, -1, 2):
            for dx in (0, 1, -1, 2):
                ux = jx + dx
                uy = jy + dy
                if n_todo % 2 == 1 and 0 <= ux < nx and 0 <= uy < ny:
                    n_todo = _add_unsampled(grid, i, uy * nx + ux, todo, n_todo)
    ox = par[ek.P_OX]
    oy = par[ek.P_OY]
    hx = 1.0 / ginv[0]
    hy = 1.0 / ginv[1]
    for k in range(0, n_todo, 2):
        na = todo[k]
        nb = todo[min(k + 1, n_todo - 1)]
        st, _, _, rest0, rest1, _, _, _, _, _, _, _, _, _, _ = _parts(
            src[0], src[1], src[2], ox + (na % nx) * hx, oy + (na // nx) * hy, height,
            ox + (nb % nx) * hx, oy + (nb // nx) * hy, height, fx, fy, par, r, acoef, inv_dmax,
            coh, imt, pairs, npair, coef, kbar, wk)  # fmt: skip
        grid[i, na] = rest0 if st == ek.OK else 0.0
        grid[i, nb] = rest1 if st == ek.OK else 0.0


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _cell_rest(grid, i, b, wx, wy, nx):  # pragma: no cover - compiled
    """The bilinear value in the cell ``b`` of robot ``i``'s grid; NaN while a node of it
    is not sampled."""
    return _blend(grid[i, b], grid[i, b + 1], grid[i, b + nx], grid[i, b + nx + 1], wx, wy)


# rows of a chunk's hearing scratch (:func:`_hear_gather`, :func:`_hear_means`): the zone-local
# microphones and source, the source's axis, the air polynomial and 1 / d_max, the direct
# path's squared damping, the room's scalars, the reflection grids' values, the tail's
# factors, then the results
(_X0, _Y0, _X1, _Y1, _PX, _PY, _PZ, _FX, _FY, _A0, _A1, _A2, _A3, _IDM, _DMP, _SPM, _MIND2, _P,
 _Q, _POWER, _GAIN, _NOISE, _REST0, _REST1, _TS, _LB, _LR, _ETAIL,
 _OK) = (j * CHUNK for j in range(29))  # fmt: skip
#: The hearing scratch's length: its rows, each :data:`CHUNK` long, one after the other in
#: one flat array (so that every row is a constant offset from the same base: the
#: compiler can tell the rows apart, and vectorizes :func:`_hear_means`).
N_HEAR = 29 * CHUNK
# the rows of the hearing's results (``res``): the mean energies and the direct share
_R0, _R1, _RS = 0, CHUNK, 2 * CHUNK


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _hear_gather(m, idx, mic, height, source, fxy, room, rpar, noise, acoef, inv_dmax, imt,
                 late_ea, grid, nx, ny, ginv, coh, pairs, npair, coef, kbar, sc
                 ):  # fmt: skip  # pragma: no cover - compiled
    """The chunk's robots ``idx[:m]`` (microphones ``mic[0:4, k]``, at ``height``): their
    inputs to :func:`_hear_means` into the scratch ``sc`` (``N_HEAR`` rows), one row per
    quantity: the reflection grids' values (bilinear in their cells, :func:`_cell`) in a
    loop of their own, so that their cache misses overlap; the cells not sampled yet (a
    NaN value) after it (:func:`_fill_cells`, its scratch allocated once for the chunk,
    only when a cell waits), so that the loop stays small; then the rest.
    ``sc[_OK + k]`` is 0 when a microphone is outside the zone (``zone_geometry``'s
    test). ``rpar``: the rooms' scalars; ``late_ea``: ``exp(P_LATEA)`` per room."""
    ox = rpar[0, ek.P_OX]  # one zone: every room has the scenario's
    oy = rpar[0, ek.P_OY]
    n_pend = 0
    for k in range(m):
        i = idx[k]
        b0, wx0, wy0 = _cell(mic[0, k] - ox, mic[1, k] - oy, ginv[0], ginv[1], nx, ny)
        b1, wx1, wy1 = _cell(mic[2, k] - ox, mic[3, k] - oy, ginv[0], ginv[1], nx, ny)
        rest0 = _cell_rest(grid, i, b0, wx0, wy0, nx)
        rest1 = _cell_rest(grid, i, b1, wx1, wy1, nx)
        sc[_REST0 + k] = rest0
        sc[_REST1 + k] = rest1
        n_pend += 0 if rest0 == rest0 and rest1 == rest1 else 1  # NaN: a cell not sampled
    if n_pend > 0:
        wk = np.empty((4, imt.shape[2]), dtype=np.float32)
        todo = np.empty(N_TODO, dtype=np.int64)
        for k in range(m):
            if sc[_REST0 + k] == sc[_REST0 + k] and sc[_REST1 + k] == sc[_REST1 + k]:
                continue
            i = idx[k]
            r = room[i]
            b0, wx0, wy0 = _cell(mic[0, k] - ox, mic[1, k] - oy, ginv[0], ginv[1], nx, ny)
            b1, wx1, wy1 = _cell(mic[2, k] - ox, mic[3, k] - oy, ginv[0], ginv[1], nx, ny)
            _fill_cells(grid, i, b0, b1, nx, ny, ginv, source[i], fxy[i, 0], fxy[i, 1],
                        height, rpar[r], r, acoef, inv_dmax[r], coh, imt, pairs, npair[r],
                        coef, kbar, wk, todo)  # fmt: skip
            sc[_REST0 + k] = _cell_rest(grid, i, b0, wx0, wy0, nx)
            sc[_REST1 + k] = _cell_rest(grid, i, b1, wx1, wy1, nx)
    for k in range(m):
        i = idx[k]
        r = room[i]
        lx = rpar[r, ek.P_LX]
        ly = rpar[r, ek.P_LY]
        lz = rpar[r, ek.P_LZ]
        tol = rpar[r, ek.P_TOL]
        x0 = mic[0, k] - ox
        y0 = mic[1, k] - oy
        x1 = mic[2, k] - ox
        y1 = mic[3, k] - oy
        sc[_X0 + k] = x0
        sc[_Y0 + k] = y0
        sc[_X1 + k] = x1
        sc[_Y1 + k] = y1
        inside = (-tol <= x0 <= lx + tol and -tol <= x1 <= lx + tol and -tol <= y0 <= ly + tol
                  and -tol <= y1 <= ly + tol and -tol <= height <= lz + tol)  # fmt: skip
        sc[_OK + k] = 1.0 if inside else 0.0
        px = source[i, 0] - ox
        py = source[i, 1] - oy
        pz = source[i, 2]
        sc[_PX + k] = px
        sc[_PY + k] = py
        sc[_PZ + k] = pz
        sc[_FX + k] = imt[r, 0, 0] * fxy[i, 0]  # the direct path's signs (+1)
        sc[_FY + k] = imt[r, 1, 0] * fxy[i, 1]
        for c in range(4):  # AIR_DEGREE + 1
            sc[_A0 + c * CHUNK + k] = acoef[r, c]
        sc[_IDM + k] = inv_dmax[r]
        sc[_DMP + k] = imt[r, 6, 0]
        sc[_SPM + k] = rpar[r, ek.P_SPM]
        sc[_MIND2 + k] = rpar[r, ek.P_MIND2]
        p = rpar[r, ek.P_P] if rpar[r, ek.P_MODE] == 1.0 else 1.0
        sc[_P + k] = p
        sc[_Q + k] = 1.0 - p
        sc[_POWER + k] = rpar[r, ek.P_SIGNAL]
        sc[_GAIN + k] = rpar[r, ek.P_GAIN]
        sc[_NOISE + k] = noise[i]
        # the tail's scale but the late level's distance term (tail_scale_at): the outside
        # factor of a source outside the zone, exp(P_LATEA), the height triangle's gain
        scale = rpar[r, ek.P_TAILSCALE] * 1.0
        if not (0.0 <= px <= lx and 0.0 <= py <= ly and 0.0 <= pz <= lz):
            inset = rpar[r, ek.P_INSET]
            dx = px - min(max(px, inset), lx - inset)
            dy = py - min(max(py, inset), ly - inset)
            dz = pz - min(max(pz, inset), lz - inset)
            extra = math.sqrt(dx * dx + dy * dy + dz * dz)
            rr = rpar[r, ek.P_OUTREF] / (rpar[r, ek.P_OUTREF] + extra)
            scale = rpar[r, ek.P_TAILSCALE] * (rr * rr)
        tri = max(0.0, 1.0 - abs(pz - height) / rpar[r, ek.P_LATEW])
        sc[_TS + k] = scale * late_ea[r] * (1.0 + rpar[r, ek.P_LATEG] * tri)
        sc[_LB + k] = rpar[r, ek.P_LATEB]
        sc[_LR + k] = rpar[r, ek.P_LATER]
        sc[_ETAIL + k] = rpar[r, ek.P_ETAIL]


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _direct_path(x, y, z, px, py, pz, fx, fy, min_d2, p, q, idm, a0, a1, a2, a3, dmp, spm, c0, c1,
                 c2, c3, c4, c5, c6):  # fmt: skip  # pragma: no cover - compiled
    """The direct path's energy (its kernel energy included, without the source power) at
    the zone-local microphone ``(x, y, z)`` from the source at ``p`` facing ``(fx, fy)``:
    :func:`_direct` with the air polynomial (``a0..a3``, in ``2 d idm - 1``) and the
    kernel-energy polynomial (``c0..c6``) unrolled, branch-free, scalars only (with the
    scratch array as an argument the compiler did not vectorize :func:`_hear_means`; with
    scalars it does)."""
    dx = x - px
    dy = y - py
    dz = z - pz
    d2 = max(dx * dx + dy * dy + dz * dz, min_d2)
    geo = math.sqrt(d2)
    cos = (dx * fx + dy * fy) / geo
    cos = min(max(cos, -1.0), 1.0)
    gain = abs(p + q * cos)
    yv = min(2.0 * geo * idm - 1.0, 1.0)
    ag = ((a0 * yv + a1) * yv + a2) * yv + a3
    amp2 = (dmp / d2) * ag * (gain * gain)
    t = geo * spm
    u = 2.0 * (t - math.floor(t)) - 1.0
    ke = (((((c0 * u + c1) * u + c2) * u + c3) * u + c4) * u + c5) * u + c6
    return ke * amp2


#: Taylor coefficients of exp near 0 (to x^12), for :func:`_exp_near0`.
_EXP = tuple(1.0 / math.factorial(k) for k in range(13))
#: The most halvings :func:`_exp_near0` takes: ``|x| <= 8``.
MAX_HALVINGS = 6


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _exp_near0(x, halvings, shrink):  # pragma: no cover - compiled
    """``exp(x)`` as a polynomial (branch-free, so that it vectorizes; numba's ``exp`` is a
    library call): Taylor to x^12 at ``x shrink`` (``shrink = 2^-halvings``), squared
    ``halvings`` times. For ``|x| shrink <= 1/8`` (:func:`exp_halvings`), within a few
    ulp."""
    y = x * shrink
    e = _EXP[12]
    for j in range(11, -1, -1):  # unrolled: constant bounds
        e = e * y + _EXP[j]
    for j in range(MAX_HALVINGS):
        e = e * e if j < halvings else e
    return e


@njit(cache=True, nogil=True, error_model="numpy")
def exp_near0(x, halvings):  # pragma: no cover - compiled
    """:func:`_exp_near0` called on its own (its shrink computed)."""
    return _exp_near0(x, halvings, 0.5**halvings)


def exp_halvings(bound: float) -> int:
    """The halvings :func:`_exp_near0` needs for ``|x| <= bound``: ``|x| / 2^h <= 1/8``."""
    if not bound <= 0.125 * 2.0**MAX_HALVINGS:
        raise ValueError(f"the fast mode's tail: the late level's exponent reaches {bound:g}, "
                         f"beyond {0.125 * 2.0**MAX_HALVINGS:g}")  # fmt: skip
    h = 0
    while bound / 2.0**h > 0.125:
        h += 1
    return h


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _hear_means(m, sc, height, coef, halvings, res):  # pragma: no cover - compiled
    """The fast mode's mean energies (``res[0]``, ``res[1]``) and the direct path's share
    (``res[2]``) of the chunk's robots ``0..m-1`` from their gathered inputs
    (:func:`_hear_gather`): the direct paths per pose (:func:`_direct_path`), the rest of
    the image part from the reflection grids, the tail's scale per pose
    (``tail_scale_at``'s, its exponential by :func:`_exp_near0`). Elementwise over the
    robots, branch-free: the compiler vectorizes it (``coef``: the kernel-energy
    polynomial, degree 6, highest power first)."""
    c0, c1, c2, c3 = float(coef[0]), float(coef[1]), float(coef[2]), float(coef[3])
    c4, c5, c6 = float(coef[4]), float(coef[5]), float(coef[6])
    shrink = 1.0
    for _ in range(halvings):
        shrink *= 0.5
    for k in range(m):
        x0 = sc[_X0 + k]
        y0 = sc[_Y0 + k]
        x1 = sc[_X1 + k]
        y1 = sc[_Y1 + k]
        px = sc[_PX + k]
        py = sc[_PY + k]
        pz = sc[_PZ + k]
        fx = sc[_FX + k]
        fy = sc[_FY + k]
        min_d2 = sc[_MIND2 + k]
        p = sc[_P + k]
        q = sc[_Q + k]
        idm = sc[_IDM + k]
        a0 = sc[_A0 + k]
        a1 = sc[_A1 + k]
        a2 = sc[_A2 + k]
        a3 = sc[_A3 + k]
        dmp = sc[_DMP + k]
        spm = sc[_SPM + k]
        d0 = _direct_path(x0, y0, height, px, py, pz, fx, fy, min_d2, p, q, idm, a0, a1, a2, a3,
                          dmp, spm, c0, c1, c2, c3, c4, c5, c6)  # fmt: skip
        d1 = _direct_path(x1, y1, height, px, py, pz, fx, fy, min_d2, p, q, idm, a0, a1, a2, a3,
                          dmp, spm, c0, c1, c2, c3, c4, c5, c6)  # fmt: skip
        dx = px - 0.5 * (x0 + x1)
        dy = py - 0.5 * (y0 + y1)
        dz = pz - height
        rm = min(math.sqrt(dx * dx + dy * dy + dz * dz), sc[_LR + k])
        e_tail = sc[_ETAIL + k] * (sc[_TS + k] * _exp_near0(sc[_LB + k] * rm, halvings, shrink))
        power = sc[_POWER + k]
        noise = sc[_NOISE + k]
        e_img0 = power * (d0 + sc[_REST0 + k])
        e_img1 = power * (d1 + sc[_REST1 + k])
        res[_R0 + k] = (e_img0 + e_tail) + noise
        res[_R1 + k] = sc[_GAIN + k] * ((e_img1 + e_tail) + noise)
        res[_RS + k] = power * (d0 + d1) / (e_img0 + e_img1 + 2.0 * (e_tail + noise))


@njit(cache=True, nogil=True, error_model="numpy")
def zone_means(sx, sy, sz, m0x, m0y, m0z, m1x, m1y, m1z, fx, fy, par, r, acoef, inv_dmax,
               coh, imt, pairs, npair, coef, kbar, out):  # fmt: skip  # pragma: no cover - compiled
    """:func:`_means` with its scratch allocated, to ``out[0:3]``."""
    wk = np.empty((4, imt.shape[2]), dtype=np.float32)
    buf = np.zeros((1, 5))
    status = _means(sx, sy, sz, m0x, m0y, m0z, m1x, m1y, m1z, fx, fy, par, r, acoef, inv_dmax,
                    coh, imt, pairs, npair, coef, kbar, buf, 0, wk)  # fmt: skip
    out[:3] = buf[0, :3]
    return status


@njit(cache=True, nogil=True, error_model="numpy")
def step_means(src, fx, fy, m0x, m0y, m1x, m1y, height, noise, r, rpar, acoef, inv_dmax, imt,
               late_ea, grid, nx, ny, ginv, coh, pairs, npair, coef, kbar, halvings, out
               ):  # fmt: skip  # pragma: no cover - compiled
    """The fast step's mean energies and direct share (``out[0:3]``) at one pose: its
    hearing (:func:`_hear_gather`, :func:`_hear_means`) for a chunk of one robot, in room
    ``r``, its noise power ``noise``, its reflection grid ``grid`` (``nx * ny`` values),
    the source at ``src`` facing ``(fx, fy)``, the microphones at ``m0``, ``m1`` (at
    ``height``; its cells sampled when first needed). Returns ``zone_stats``'s status
    codes (``out`` untouched when not OK)."""
    idx = np.zeros(1, dtype=np.int64)
    mic = np.empty((4, 1))
    mic[0, 0] = m0x
    mic[1, 0] = m0y
    mic[2, 0] = m1x
    mic[3, 0] = m1y
    sc = np.empty(N_HEAR)
    res = np.empty(3 * CHUNK)
    _hear_gather(1, idx, mic, height, src.reshape((1, 3)), np.array([[fx, fy]]), np.full(1, r),
                 rpar, np.full(1, noise), acoef, inv_dmax, imt, late_ea,
                 grid.reshape((1, grid.size)), nx, ny, ginv, coh, pairs, npair, coef, kbar,
                 sc)  # fmt: skip
    if sc[_OK] != 1.0:
        return ek.MIC_OUTSIDE
    _hear_means(1, sc, height, coef, halvings, res)
    out[0] = res[_R0]
    out[1] = res[_R1]
    out[2] = res[_RS]
    return ek.OK


@njit(cache=True, nogil=True, error_model="numpy")
def share_table(src, fx, fy, near, far, start, geom, par, air, coh, img, g, wbv, kern, imt, r,
                coef, acoef, inv_dmax, grid, gi, nx, ny, ginv, rpar, late_ea, pairs, npair, kbar,
                halvings, tab):  # fmt: skip  # pragma: no cover - compiled
    """The fast mode's table ``tab`` (K, 4) of one episode, sorted by direct share: at K
    microphone midpoints from ``near`` (the desired pose's) to ``far`` (the start's),
    facing the source, the last one the ``start`` pose itself, the direct share of the
    energy (the fast step's, :func:`step_means`: room ``r`` of the stacked tables ``imt``,
    ``acoef``, ``inv_dmax``, ``rpar`` (the rooms' scalars) and ``late_ea``, the episode's
    reflection grid ``grid[gi]``) and the full model's covariance relative to the mean
    (``par``: the robot's scalars, ``air`` ... ``kern``: its room's full tables)."""
    k_n = tab.shape[0]
    off = geom[0]
    full = np.zeros(5)
    nf, ni = ek.scratch_sizes(img.shape[0], wbv.size)
    fs = np.empty(nf)
    iscr = np.empty(ni, dtype=np.int64)
    order = ek.new_order(img.shape[0])  # kept from one pose to the next (the same numbers)
    noise = par[ek.P_NOISE] + par[ek.P_SELF]
    means = np.zeros(3)
    for k in range(k_n):
        w = k / (k_n - 1)
        mx = (1.0 - w) * near[0] + w * far[0]
        my = (1.0 - w) * near[1] + w * far[1]
        th = math.atan2(src[1] - my, src[0] - mx)
        x = mx - off * math.cos(th)
        y = my - off * math.sin(th)
        if k == k_n - 1:
            x, y, th = start[0], start[1], start[2]
        m = bk._mics(x, y, th, geom[0], geom[1], geom[2])
        a = ek.zone_stats_into(src[0], src[1], src[2], m[0], m[1], m[2], m[3], m[4], m[5], fx,
                               fy, 0.0, par, air, coh, img, g, wbv, kern, full, fs,
                               iscr, order)  # fmt: skip
        b = step_means(src, fx, fy, m[0], m[1], m[3], m[4], m[2], noise, r, rpar, acoef,
                       inv_dmax, imt, late_ea, grid[gi], nx, ny, ginv, coh, pairs, npair, coef,
                       kbar, halvings, means)  # fmt: skip
        if a != ek.OK or b != ek.OK:  # both ends are inside the workspace
            for c in range(4):
                tab[k, c] = tab[k - 1, c] if k > 0 else 0.0
            continue
        m0 = full[0]
        m1 = full[1]
        tab[k, 0] = means[2]
        tab[k, 1] = full[2] / (m0 * m0)
        tab[k, 2] = full[3] / (m0 * m1)
        tab[k, 3] = full[4] / (m1 * m1)
    order = np.argsort(tab[:, 0], kind="mergesort")
    sorted_tab = tab[order].copy()
    tab[:, :] = sorted_tab


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _relative_at(tab, i, share):  # pragma: no cover - compiled
    """:func:`._kernels._relative` of robot ``i``'s table ``tab[i]`` ((n, K, 4)),
    branch-free: the interval found by counting the inner nodes below ``share``, the
    weight clipped to [0, 1] (held at the ends)."""
    k_n = tab.shape[1]
    j = 0
    for k in range(1, k_n - 1):
        j += 1 if tab[i, k, 0] < share else 0
    lo = tab[i, j, 0]
    span = tab[i, j + 1, 0] - lo
    w = (share - lo) / span if span > 0.0 else 0.0
    w = min(max(w, 0.0), 1.0)
    v = 1.0 - w
    return (v * tab[i, j, 1] + w * tab[i, j + 1, 1], v * tab[i, j, 2] + w * tab[i, j + 1, 2],
            v * tab[i, j, 3] + w * tab[i, j + 1, 3])  # fmt: skip


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _move_chunk(lo, hi, command, dt, steps, pose, heading, geom, box, room, status, mic
                ):  # fmt: skip  # pragma: no cover - compiled
    """The robots ``lo..hi-1`` move along their arcs (those RUNNING; the others keep
    their pose): :func:`._kernels._move_fast`'s arc with the heading's cosine and sine
    from ``heading`` (rotated by the turn and renormalised: one Newton step of
    ``1 / sqrt(c^2 + s^2)``). ``mic[0:4, k]``: the new microphone positions (left x, y,
    right x, y) of robot ``lo + k``; ``mic[4, k]``: _HEARD when its pose and microphones
    are inside the inner box of its room's workspace, _NEAR_WALL when that test fails
    (the margin ring decides: :func:`_walls`), _SKIP when it is not running."""
    off = geom[0]
    half = 0.5 * geom[1]
    two_pi = 2.0 * math.pi
    for i in range(lo, hi):  # the turns' cosine and sine, Taylor polynomials (|a| <= 0.5)
        a = command[i, 1] * dt
        a2 = a * a
        c = _C7
        s = _S7
        for k in range(6, -1, -1):  # unrolled by the compiler: constant bounds
            c = c * a2 + _COS[k]
            s = s * a2 + _SIN[k]
        mic[0, i - lo] = c
        mic[1, i - lo] = a * s
    for i in range(lo, hi):  # larger turns: libm, as _turn
        a = command[i, 1] * dt
        if abs(a) > 0.5:
            mic[0, i - lo] = math.cos(a)
            mic[1, i - lo] = math.sin(a)
    for i in range(lo, hi):
        k = i - lo
        run = status[i] == RUNNING
        u = command[i, 0]
        omega = command[i, 1]
        x = pose[i, 0]
        y = pose[i, 1]
        theta = pose[i, 2]
        c = heading[i, 0]
        s = heading[i, 1]
        a = omega * dt
        ca = mic[0, k]
        sa = mic[1, k]
        c1 = c * ca - s * sa  # cos(theta + a)
        s1 = s * ca + c * sa
        straight = abs(omega) < 1e-9
        rr = u / (1.0 if straight else omega)
        ch = 1.0 - a * a / 8.0  # the mid-heading's cosine and sine: a/2 is below 1e-9 rad
        sh = 0.5 * a
        xn = x + u * dt * (c * ch - s * sh) if straight else x + rr * (s1 - s)
        yn = y + u * dt * (s * ch + c * sh) if straight else y - rr * (c1 - c)
        tn = theta + a
        tn -= two_pi * math.floor((tn + math.pi) * _INV_TWO_PI)
        tn = math.pi if tn == -math.pi else tn  # atan2's range, (-pi, pi]
        nrm = 1.5 - 0.5 * (c1 * c1 + s1 * s1)
        c1 *= nrm
        s1 *= nrm
        mx = xn + off * c1
        my = yn + off * s1
        hx = -half * s1
        hy = half * c1
        lx = mx + hx
        ly = my + hy
        rx = mx - hx
        ry = my - hy
        b = room[i]
        b0, b1, b2, b3 = box[b, 0], box[b, 1], box[b, 2], box[b, 3]
        inner = ((b0 <= xn) & (xn <= b2) & (b1 <= yn) & (yn <= b3) & (b0 <= lx) & (lx <= b2)
                 & (b1 <= ly) & (ly <= b3) & (b0 <= rx) & (rx <= b2) & (b1 <= ry)
                 & (ry <= b3))  # fmt: skip
        pose[i, 0] = xn if run else x
        pose[i, 1] = yn if run else y
        pose[i, 2] = tn if run else theta
        heading[i, 0] = c1 if run else c
        heading[i, 1] = s1 if run else s
        steps[i] += 1 if run else 0
        mic[0, k] = lx
        mic[1, k] = ly
        mic[2, k] = rx
        mic[3, k] = ry
        mic[4, k] = (_HEARD if inner else _NEAR_WALL) if run else _SKIP


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _walls(lo, hi, idx, pose, box, ring, room, energies, status, mic
           ):  # fmt: skip  # pragma: no cover - compiled
    """The margin ring's test (:func:`._kernels._clear`) for the robots near a wall: a
    robot that left the workspace gets COLLISION and NaN energies, and is not heard."""
    for k in range(hi - lo):
        if mic[4, k] != _NEAR_WALL:
            continue
        i = idx[k]
        b = box[room[i]]
        if (bk._clear(pose[i, 0], pose[i, 1], b, ring) and bk._clear(mic[0, k], mic[1, k], b, ring)
                and bk._clear(mic[2, k], mic[3, k], b, ring)):  # fmt: skip
            mic[4, k] = _HEARD
        else:
            mic[4, k] = _SKIP
            energies[i, 0] = np.nan
            energies[i, 1] = np.nan
            status[i] = COLLISION


@njit(cache=True, nogil=True, error_model="numpy")
def _chunk_fast(
    ch, n, which, moving, command, dt, limit, steps, pose, heading, source, fxy, sounding,
    quiet, qnormals, qcursor, geom, box, ring, room, rpar, noise, acoef, inv_dmax, pairs, npair,
    coh, imt, coef, kbar, rel_cov, grid, nx, ny, ginv, late_ea, halvings, normals, cursor,
    stats, energies, status,
):  # fmt: skip  # pragma: no cover - compiled
    """Chunk ``ch`` of :data:`CHUNK` robots, stage by stage (module doc): move (if
    ``moving``), the walls, the means, the relative covariance and the draw; ``which``
    (when not ``moving``): the robots to hear, ``n`` of them. A gated source
    (``sounding``, ``quiet``, ``qnormals``, ``qcursor``: :func:`._kernels.run`) is silent at
    the steps where ``sounding`` is 0: there the window is drawn from the noise alone."""
    lo = ch * CHUNK
    hi = min(n, lo + CHUNK)
    m = hi - lo
    mic = np.empty((5, CHUNK))
    idx = np.empty(CHUNK, dtype=np.int64)
    sc = np.empty(N_HEAR)
    res = np.empty(3 * CHUNK)
    height = geom[2]
    gated = sounding.shape[0] > 0
    if moving:
        _move_chunk(lo, hi, command, dt, steps, pose, heading, geom, box, room, status, mic)
        for k in range(m):
            idx[k] = lo + k
        _walls(lo, hi, idx, pose, box, ring, room, energies, status, mic)
    else:
        off = geom[0]
        half = 0.5 * geom[1]
        for k in range(m):
            i = which[lo + k]
            idx[k] = i
            c = heading[i, 0]
            s = heading[i, 1]
            mx = pose[i, 0] + off * c
            my = pose[i, 1] + off * s
            mic[0, k] = mx - half * s
            mic[1, k] = my + half * c
            mic[2, k] = mx + half * s
            mic[3, k] = my - half * c
            mic[4, k] = _HEARD
    heard = 0
    for k in range(m):
        heard += 1 if mic[4, k] == _HEARD else 0
    if heard == 0:  # every robot of the chunk has ended its episode or hit a wall
        return
    _hear_gather(m, idx, mic, height, source, fxy, room, rpar, noise, acoef, inv_dmax, imt,
                 late_ea, grid, nx, ny, ginv, coh, pairs, npair, coef, kbar, sc)  # fmt: skip
    _hear_means(m, sc, height, coef, halvings, res)
    for k in range(m):
        if mic[4, k] != _HEARD:
            continue
        i = idx[k]
        if sc[_OK + k] != 1.0:  # a microphone outside the zone
            mic[4, k] = _SKIP
            energies[i, 0] = np.nan
            energies[i, 1] = np.nan
            continue
        if gated and sounding[steps[i]] == 0:  # the source's silence: the noise alone
            for v in range(5):
                stats[i, v] = quiet[i, v]
            q = qcursor[i]
            e0, e1 = bk._draw_fast(quiet[i, 0], quiet[i, 1], quiet[i, 2], quiet[i, 3],
                                   quiet[i, 4], qnormals[i, q], qnormals[i, q + 1])  # fmt: skip
            energies[i, 0] = e0
            energies[i, 1] = e1
            qcursor[i] = q + 2
            continue
        m0 = res[_R0 + k]
        m1 = res[_R1 + k]
        r00, r01, r11 = _relative_at(rel_cov, i, res[_RS + k])
        c00 = r00 * m0 * m0
        c01 = r01 * m0 * m1
        c11 = r11 * m1 * m1
        stats[i, 0] = m0
        stats[i, 1] = m1
        stats[i, 2] = c00
        stats[i, 3] = c01
        stats[i, 4] = c11
        c = cursor[i]
        e0, e1 = bk._draw_fast(m0, m1, c00, c01, c11, normals[i, c], normals[i, c + 1])
        energies[i, 0] = e0
        energies[i, 1] = e1
        cursor[i] = c + 2
    if moving:
        for i in range(lo, hi):
            if status[i] == RUNNING:
                status[i] = TIMEOUT if steps[i] >= limit else RUNNING


@njit(cache=True, parallel=True, nogil=True, error_model="numpy")
def run_fast(
    n, which, moving, command, dt, limit, steps, pose, heading, source, fxy, sounding,
    quiet, qnormals, qcursor, geom, box, ring, room, rpar, noise, acoef, inv_dmax, pairs, npair,
    coh, imt, coef, kbar, rel_cov, grid, nx, ny, ginv, late_ea, halvings, normals, cursor,
    stats, energies, status,
):  # fmt: skip  # pragma: no cover - compiled
    """:func:`._kernels.run` in the fast mode, in chunks over the threads; ``heading``
    (n, 2): each robot's heading cosine and sine (kept with ``pose``)."""
    for ch in prange((n + CHUNK - 1) // CHUNK):
        _chunk_fast(ch, n, which, moving, command, dt, limit, steps, pose, heading, source, fxy,
                    sounding, quiet, qnormals, qcursor, geom, box, ring, room, rpar, noise, acoef,
                    inv_dmax, pairs, npair, coh, imt, coef, kbar, rel_cov, grid, nx, ny, ginv,
                    late_ea, halvings, normals, cursor, stats, energies, status)  # fmt: skip


@njit(cache=True, nogil=True, error_model="numpy")
def run_fast_serial(
    n, which, moving, command, dt, limit, steps, pose, heading, source, fxy, sounding,
    quiet, qnormals, qcursor, geom, box, ring, room, rpar, noise, acoef, inv_dmax, pairs, npair,
    coh, imt, coef, kbar, rel_cov, grid, nx, ny, ginv, late_ea, halvings, normals, cursor,
    stats, energies, status,
):  # fmt: skip  # pragma: no cover - compiled
    """:func:`run_fast` on the calling thread."""
    for ch in range((n + CHUNK - 1) // CHUNK):
        _chunk_fast(ch, n, which, moving, command, dt, limit, steps, pose, heading, source, fxy,
                    sounding, quiet, qnormals, qcursor, geom, box, ring, room, rpar, noise, acoef,
                    inv_dmax, pairs, npair, coh, imt, coef, kbar, rel_cov, grid, nx, ny, ginv,
                    late_ea, halvings, normals, cursor, stats, energies, status)  # fmt: skip


bk._drop_stale_cache(_means, zone_means, reflection_grid, _fill_cells, step_means, share_table,
                     _chunk_fast, run_fast, run_fast_serial)  # fmt: skip
