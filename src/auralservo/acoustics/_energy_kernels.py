"""Compiled per-pose kernel of the energy engine (numba); see :mod:`.energy_engine`.

One jitted function, :func:`zone_stats`, evaluates the mean and covariance of one zone's
window energies for one pose: image sources, distances, directivity (the first-order family
``|p + (1 - p) cos|``), fractional-delay kernel energy, arrival bins and the lag-weighted
second moments.  It is a line-by-line transcription of the NumPy reference
``energy_engine._zone_stats_reference`` (same operations in the same order wherever the
order changes a rounding; sums may differ in the last bits), which the tests compare it to.

Two changes for simulator fidelity (the signature is unchanged; ``par`` grew):

* air absorption: every image's energy is multiplied by the air's energy gain at its
  path length, a table on a uniform distance grid stored in ``par`` after the scalars
  (``P_AIRN`` values from ``par[P_AIRAT]``, spacing ``P_AIRDR``; ``P_AIRN = 0``: none);
* coherent images: images that arrive at a microphone within the fractional-delay
  kernel's span (80 samples) add as amplitudes, as in the signal engine's RIR: the mean
  gains ``2 sum_{i<j} a_i a_j rho(t_j - t_i)`` (``rho``: the kernel coherence table in
  ``par``, ``P_COHN`` values from ``par[P_COHAT]``, spacing ``P_COHDX`` samples).  The
  fluctuation terms use this mean; the pair sums stay incoherent.

Everything per zone and per engine is packed by ``energy_engine`` into a few arrays, so a
call unboxes few arguments: ``par`` (scalars, indexed by the ``P_*`` constants below,
then the air and coherence tables),
``img`` (``(n_images, 7)``: mirror signs, offsets, squared damping), ``g`` (the tail's
lag-weighted density on the arrival grid), ``wbv`` (bin lag weights ``w(|b0 - b1|)``),
``kern`` (``(2, k)``: the fractional-delay kernel energy table, grid and values).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# The kernels that allocate nothing and return no array are compiled without numba's
# reference counting (``_nrt=False``): each view they take of their scratch and tables
# (about forty a pose) would otherwise cost an atomic increment and decrement. Their
# callers hold the arrays.

#: Samples per arrival-time bin for the image-pair sums.
BIN = 128

# indices into ``par``
P_OX = 0  # zone origin x (m)
P_OY = 1  # zone origin y (m)
P_LX = 2  # zone size (m)
P_LY = 3
P_LZ = 4
P_SPM = 5  # samples per metre, fs / c
P_DELAY = 6  # global RIR delay (samples)
P_NEARLY = 7  # early RIR length (samples)
P_MIND2 = 8  # squared minimum distance (m^2)
P_ETAIL = 9  # tail energy, omni source
P_NOISE = 10  # ambient noise power of the zone
P_KTT = 11  # tail-tail lag sum (m != 0)
P_P2 = 12  # sum of the squared tail density
P_INSET = 13  # reflections of a source outside start this far inside (m)
P_OUTREF = 14  # reference distance of the outside tail factor (m)
P_SIGNAL = 15  # source power
P_TAILSCALE = 16  # signal_power / Q
P_MODE = 17  # 0 omnidirectional, 1 first-order |p + (1 - p) cos|
P_P = 18  # p of the first-order pattern
P_SELF = 19  # microphone self-noise power
P_GBAR = 20  # mean diffuse coherence^2 (tail)
P_NGBAR = 21  # same for the ambient noise (0 if independent)
P_DOF = 22  # degrees-of-freedom factor of the signal terms
P_WINDOW = 23  # window length N (samples)
P_GAIN = 24  # energy gain of the right channel
P_TOL = 25  # MIC_TOLERANCE (m)
P_MICINSET = 26  # MIC_INSET (m): reflections are heard from at least this far inside
P_AIRN = 27  # number of air-absorption table values (0: no air absorption)
P_AIRDR = 28  # spacing (m) of the air table, which starts at 0 m
P_AIRAT = 29  # index in ``par`` of the air table's first value
P_COHN = 30  # number of kernel-coherence table values
P_COHDX = 31  # spacing (samples) of the coherence table, which starts at 0
P_COHAT = 32  # index in ``par`` of the coherence table's first value
P_LATEA = 33  # late level: ln of its energy factor at r = 0 (rir.RIRModel.pose_tail_factor)
P_LATEB = 34  # its slope with distance (1/m)
P_LATER = 35  # the distance (m) is clipped to this
P_LATEG = 36  # gain of the coherent floor-ceiling images at equal heights
P_LATEW = 37  # half-width (m) of that gain's triangle in the height difference
#: Number of scalar parameters; the tables follow them in ``par``.
N_PAR = 38

#: Status codes of :func:`zone_stats`.
OK = 0
MIC_OUTSIDE = 1
#: ``order[0]`` of an arrival-order cache that holds no order (:func:`coherent_sums`).
NO_ORDER = -1


@njit(cache=True, nogil=True, error_model="numpy")
def zone_stats(
    sx, sy, sz, m0x, m0y, m0z, m1x, m1y, m1z, fx, fy, fz, par, img, g, wbv, kern, out
):  # pragma: no cover - compiled (its equivalence to the reference is tested)
    """Mean and covariance of one zone's window energies; ``out`` gets 5 values.

    ``par`` is the scalars (``N_PAR``) followed by the air and kernel-coherence tables
    (module doc): build it with ``EnergyEngine._pack``, not by hand.  The mean includes
    air absorption and the interference of images closer than the kernel's span.

    Returns :data:`MIC_OUTSIDE` (``out`` untouched) when a microphone is more than
    ``MIC_TOLERANCE`` outside the zone, else :data:`OK` with ``out = (mean_left,
    mean_right, var_left, cov, var_right)`` (the right channel's gain included).
    """
    return zone_stats_ordered(sx, sy, sz, m0x, m0y, m0z, m1x, m1y, m1z, fx, fy, fz, par, img, g,
                              wbv, kern, out, new_order(img.shape[0]))  # fmt: skip


@njit(cache=True, nogil=True, error_model="numpy")
def zone_stats_ordered(
    sx, sy, sz, m0x, m0y, m0z, m1x, m1y, m1z, fx, fy, fz, par, img, g, wbv, kern, out, order
):  # fmt: skip  # pragma: no cover - compiled (its equivalence to the reference is tested)
    """:func:`zone_stats` with the caller's arrival-order cache ``order``
    (:func:`new_order`), kept from one pose to the next (the same outputs; it saves the
    sort's work, see :func:`coherent_sums`)."""
    air, coh = tables(par)
    nf, ni = scratch_sizes(img.shape[0], wbv.size)
    return zone_stats_into(sx, sy, sz, m0x, m0y, m0z, m1x, m1y, m1z, fx, fy, fz, par, air, coh,
                           img, g, wbv, kern, out, np.empty(nf),
                           np.empty(ni, dtype=np.int64), order)  # fmt: skip


@njit(cache=True, nogil=True)
def new_order(n_images):  # pragma: no cover - compiled
    """An empty arrival-order cache for ``n_images`` images (:func:`coherent_sums`)."""
    order = np.zeros(2 * n_images, dtype=np.int32)
    order[0] = NO_ORDER
    return order


@njit(cache=True, nogil=True)
def tables(par):  # pragma: no cover - compiled
    """The air and kernel-coherence tables packed after the scalars of ``par`` (views)."""
    air_at = int(par[P_AIRAT])
    coh_at = int(par[P_COHAT])
    return (par[air_at : air_at + int(par[P_AIRN])], par[coh_at : coh_at + int(par[P_COHN])])


@njit(cache=True, nogil=True)
def scratch_sizes(n_images, n_bins):  # pragma: no cover - compiled
    """Lengths of the float and integer scratch arrays of :func:`zone_stats_into`."""
    return 2 * n_bins + 17 * n_images + 2, n_images + 1


@njit(cache=True, nogil=True, error_model="numpy", _nrt=False)
def coherent_sums(a0, t0, a1, t1, n, coh, coh_dx, order, cnt, srt):  # pragma: no cover - compiled
    """``sum_{i<j} a_i a_j rho(|t_j - t_i|)`` at both microphones (amplitudes ``a0``,
    ``a1``, arrival times ``t0``, ``t1`` in samples), over the pairs closer than the
    coherence span (``rho``: the table ``coh``, spacing ``coh_dx``; 0 beyond it).

    The images are put in arrival order, exactly: at microphone 0 by time, ties by index;
    at microphone 1 by time, ties in microphone 0's order. That order is unique, so the
    sums do not depend on where the sort starts. ``order`` (``2 n`` int32: microphone 0's
    order, then microphone 1's) is where it starts and gets this pose's: the caller may
    keep it from one pose to the next (a robot moves little in a period: a few swaps),
    or set ``order[0] = NO_ORDER`` (:func:`new_order`), and then a counting sort into
    ``n`` buckets gives the start. In time order, each image's partners are the images
    after it up to the first one beyond the span, a window whose end only moves forward:
    every pair examined is a pair that counts. Integer scratch ``cnt`` (``n + 1``), float
    scratch ``srt`` (``4 n + 2``)."""
    coh_n = coh.size
    if n < 2 or coh_n < 2:
        return 0.0, 0.0
    inv_dx = 1.0 / coh_dx
    su0 = srt[0 : n + 1]  # times in units of the table's spacing, in time order; a sentinel
    sa0 = srt[n + 1 : 2 * n + 1]
    su1 = srt[2 * n + 1 : 3 * n + 2]
    sa1 = srt[3 * n + 2 : 4 * n + 2]
    o0 = order[0:n]
    o1 = order[n : 2 * n]
    fresh = order[0] == NO_ORDER
    if fresh:
        _bucket_order(t0, n, inv_dx, o0, cnt, su0)
    else:
        for q in range(n):
            su0[q] = t0[np.uint64(o0[q])] * inv_dx
    _keyed_insertion(su0, o0, n, t0)
    for q in range(n):
        if fresh:  # microphone 1 starts from microphone 0's order (a few swaps)
            o1[q] = o0[q]
        su1[q] = t1[np.uint64(o1[q])] * inv_dx
    _keyed_insertion(su1, o1, n, t0)
    for q in range(n):
        sa0[q] = a0[np.uint64(o0[q])]
        sa1[q] = a1[np.uint64(o1[q])]
    su0[n] = math.inf
    su1[n] = math.inf
    return (_window_sum(su0, sa0, n, coh), _window_sum(su1, sa1, n, coh))


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _bucket_order(t, n, scale, idx, cnt, st):  # pragma: no cover - compiled
    """A counting sort of ``t[:n]`` into ``n`` buckets over its range (stable): the
    images' indices into ``idx``, their times times ``scale`` into ``st``, nearly in
    time order."""
    tmin = t[0]
    tmax = t[0]
    for j in range(1, n):
        tmin = min(tmin, t[j])
        tmax = max(tmax, t[j])
    inv_w = (n - 1) / (tmax - tmin) if tmax > tmin else 0.0
    for k in range(n + 1):
        cnt[k] = 0
    one = np.uint64(1)  # unsigned indices (here and in the helpers): no negative-index wrap
    for j in range(n):
        cnt[np.uint64(min(int((t[j] - tmin) * inv_w), n - 1)) + one] += 1
    for k in range(n):
        cnt[k + 1] += cnt[k]
    for j in range(n):
        k = np.uint64(min(int((t[j] - tmin) * inv_w), n - 1))
        q = np.uint64(cnt[k])
        idx[q] = j
        st[q] = t[j] * scale
        cnt[k] = q + one


@njit(cache=True, nogil=True, inline="always")
def _keyed_insertion(t, idx, n, t0):  # pragma: no cover - compiled
    """Insertion sort of ``t[:n]`` ascending with the image indices ``idx`` alongside,
    ties by the images' times ``t0``, then by index: one order whatever the start. (At
    microphone 0, ``t`` is ``t0`` scaled: the same order as by ``t0`` and index.)"""
    one = np.uint64(1)  # unsigned indices: no negative-index wrap
    for j in range(1, n):
        u = t[j]
        v = idx[j]
        if _after(t[j - 1], idx[j - 1], u, v, t0):
            i = np.uint64(j)
            while i >= one and _after(t[i - one], idx[i - one], u, v, t0):
                t[i] = t[i - one]
                idx[i] = idx[i - one]
                i -= one
            t[i] = u
            idx[i] = v


@njit(cache=True, nogil=True, inline="always")
def _after(s, a, u, b, t0):  # pragma: no cover - compiled
    """Whether image ``a`` at time ``s`` comes after image ``b`` at time ``u``: by time,
    ties by ``t0``, then by index."""
    if s != u:
        return s > u
    ta = t0[np.uint64(a)]
    tb = t0[np.uint64(b)]
    if ta != tb:
        return ta > tb
    return a > b


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _window_sum(su, sa, n, coh):  # pragma: no cover - compiled
    """``sum_{p<q, su_q - su_p <= top} sa_p sa_q rho(su_q - su_p)`` for ascending ``su``
    (times over the table's spacing; ``su[n]`` an infinite sentinel), ``rho`` interpolated
    linearly in ``coh`` (``top``: its last index) as ``c_k + w (c_{k+1} - c_k)``."""
    coh_n = coh.size
    top = coh_n - 1.0
    kmax = coh_n - 2
    total = 0.0
    e = 1
    for p in range(n - 1):
        ua = su[p]
        lim = ua + top
        while su[np.uint64(e)] <= lim:
            e += 1
        aa = sa[p]
        for q in range(p + 1, e):
            u = su[q] - ua
            k_c = min(int(u), kmax)
            w_c = u - k_c
            kc = np.uint64(k_c)  # unsigned indices: no negative-index wrap to test
            c_k = coh[kc]
            total += aa * sa[np.uint64(q)] * (c_k + w_c * (coh[kc + np.uint64(1)] - c_k))
    return total


@njit(cache=True, nogil=True, inline="always")
def zone_geometry(sx, sy, sz, m0x, m0y, m0z, m1x, m1y, m1z, par):  # pragma: no cover - compiled
    """The zone-local geometry of one pose, shared by every kernel that evaluates one:
    (inside, the microphones (x0..z1), the points their reflections are heard from
    (r0x..r1z), the source (px, py, pz), the point its reflections start from (cx, cy,
    cz) and the extra path to it, ``extra``). ``inside`` is False (and the rest zeros)
    when a microphone is outside the zone by more than its tolerance."""
    ox = par[P_OX]
    oy = par[P_OY]
    lx = par[P_LX]
    ly = par[P_LY]
    lz = par[P_LZ]
    tol = par[P_TOL]
    # room-local microphones
    x0 = m0x - ox
    y0 = m0y - oy
    z0 = m0z - 0.0
    x1 = m1x - ox
    y1 = m1y - oy
    z1 = m1z - 0.0
    if not (
        -tol <= x0 <= lx + tol
        and -tol <= x1 <= lx + tol
        and -tol <= y0 <= ly + tol
        and -tol <= y1 <= ly + tol
        and -tol <= z0 <= lz + tol
        and -tol <= z1 <= lz + tol
    ):
        z = 0.0
        return (False, z, z, z, z, z, z, z, z, z, z, z, z, z, z, z, z, z, z, z)
    # rir.reflection_offsets: reflections of a microphone near a wall, or outside, are
    # heard from MIC_INSET inside (the direct path stays true)
    mi = par[P_MICINSET]
    ix = min(mi, 0.5 * lx)
    iy = min(mi, 0.5 * ly)
    iz = min(mi, 0.5 * lz)
    near = not (
        ix <= x0 <= lx - ix
        and ix <= x1 <= lx - ix
        and iy <= y0 <= ly - iy
        and iy <= y1 <= ly - iy
        and iz <= z0 <= lz - iz
        and iz <= z1 <= lz - iz
    )
    if near:
        r0x = min(max(x0, ix), lx - ix)
        r0y = min(max(y0, iy), ly - iy)
        r0z = min(max(z0, iz), lz - iz)
        r1x = min(max(x1, ix), lx - ix)
        r1y = min(max(y1, iy), ly - iy)
        r1z = min(max(z1, iz), lz - iz)
    else:
        r0x, r0y, r0z, r1x, r1y, r1z = x0, y0, z0, x1, y1, z1
    # room-local source; outside the zone its reflections start from an inset point
    px = sx - ox
    py = sy - oy
    pz = sz - 0.0
    if 0.0 <= px <= lx and 0.0 <= py <= ly and 0.0 <= pz <= lz:
        cx, cy, cz = px, py, pz
        extra = 0.0
    else:
        inset = par[P_INSET]
        cx = min(max(px, inset), lx - inset)
        cy = min(max(py, inset), ly - inset)
        cz = min(max(pz, inset), lz - inset)
        dx = px - cx
        dy = py - cy
        dz = pz - cz
        extra = math.sqrt(dx * dx + dy * dy + dz * dz)
    return (True, x0, y0, z0, x1, y1, z1, r0x, r0y, r0z, r1x, r1y, r1z, px, py, pz,
            cx, cy, cz, extra)


@njit(cache=True, nogil=True, inline="always")
def late_factor(px, py, pz, x0, y0, z0, x1, y1, z1, par):  # pragma: no cover - compiled
    """Energy factor of the tail for a zone-local pose (source ``p``, microphones 0 and 1):
    ``exp(A + B min(r, R)) (1 + G max(0, 1 - |dz| / W))`` for the distance ``r`` from the
    source to the microphones' midpoint and the height difference ``dz``
    (``rir.RIRModel.pose_tail_factor``; ``par[P_LATE*]``)."""
    dx = px - 0.5 * (x0 + x1)
    dy = py - 0.5 * (y0 + y1)
    dz = pz - 0.5 * (z0 + z1)
    r = min(math.sqrt(dx * dx + dy * dy + dz * dz), par[P_LATER])
    tri = max(0.0, 1.0 - abs(dz) / par[P_LATEW])
    return math.exp(par[P_LATEA] + par[P_LATEB] * r) * (1.0 + par[P_LATEG] * tri)


@njit(cache=True, nogil=True, inline="always")
def tail_scale_at(par, extra, px, py, pz, x0, y0, z0, x1, y1, z1):  # pragma: no cover - compiled
    """The diffuse tail's scale at one pose (zone-local source ``p*`` and microphones
    ``x0..z1``, the source's ``extra`` path outside the zone): ``signal_power / Q``, times
    the outside factor ``(r / (r + extra))^2`` for a source outside the zone, times the
    pose's late level (:func:`late_factor`). The one place that computes it: the full
    kernel and the batched fast mode both call it."""
    if extra > 0.0:
        r = par[P_OUTREF] / (par[P_OUTREF] + extra)
        scale = par[P_TAILSCALE] * (r * r)
    else:
        scale = par[P_TAILSCALE] * 1.0
    return scale * late_factor(px, py, pz, x0, y0, z0, x1, y1, z1, par)


@njit(cache=True, nogil=True, error_model="numpy", _nrt=False)
def _image_points(img, cx, cy, cz, fx, fy, fz, pts):  # pragma: no cover - compiled
    """The reflections' image points (images ``j >= 1``, from the reflections' start ``c``)
    into the rows of ``pts`` ((7, n)): x, y, z, the facing's components with the image's
    mirror signs (``s_x f_x``, ...), the squared damping; contiguous rows, so that the
    paths' loop (:func:`_reflection_paths`) runs in vectors."""
    for j in range(1, img.shape[0]):
        sx = img[j, 0]
        sy = img[j, 1]
        sz = img[j, 2]
        pts[0, j] = sx * cx + img[j, 3]
        pts[1, j] = sy * cy + img[j, 4]
        pts[2, j] = sz * cz + img[j, 5]
        pts[3, j] = sx * fx
        pts[4, j] = sy * fy
        pts[5, j] = sz * fz
        pts[6, j] = img[j, 6]


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _gain2(dx, dy, dz, gx, gy, gz, geo, p, q):  # pragma: no cover - compiled
    """The first-order directivity's energy gain ``|p + q cos|^2`` for the path
    ``(dx, dy, dz)`` of length ``geo`` and the source's facing ``g`` as its image sees it
    (the cosine clamped to [-1, 1]). Scalars only, so that the paths' loop vectorizes."""
    cos = (dx * gx + dy * gy + dz * gz) / geo
    cos = min(max(cos, -1.0), 1.0)
    gain = abs(p + q * cos)
    return gain * gain


@njit(cache=True, nogil=True, inline="always")
def _arrival_bin(t, delay, n_early):  # pragma: no cover - compiled
    """An arrival at ``t`` samples: its index on the early RIR's grid (after the global
    ``delay``, held at ``n_early``) and its arrival-time bin (:data:`BIN` samples)."""
    idx = int(t + delay)
    if idx > n_early:
        idx = n_early
    return idx, idx // BIN


@njit(cache=True, nogil=True, error_model="numpy", _nrt=False)
def _reflection_paths(ax, ay, az, pts, n, extra, min_d2, spm, cardioid, p, q, air_dr, pre, gg,
                      ua, times):  # fmt: skip  # pragma: no cover - compiled
    """One microphone's reflection paths (images ``j >= 1``, points ``pts``:
    :func:`_image_points`; ``a``: the point the microphone's reflections are heard from),
    elementwise: ``pre`` the squared damping over the squared path, ``gg`` the
    directivity's energy gain ``|p + q cos|^2`` (1 when omnidirectional), ``ua`` the path
    over the air table's spacing, ``times`` the arrival time (samples). Branch-free but
    for the loop-invariant choices, so that the compiler vectorizes it; image 0 (the
    direct path) is :func:`_direct_path`."""
    has_extra = extra > 0.0
    ix = pts[0]
    iy = pts[1]
    iz = pts[2]
    gx = pts[3]
    gy = pts[4]
    gz = pts[5]
    dmp = pts[6]
    for j in range(1, n):
        dx = ax - ix[j]
        dy = ay - iy[j]
        dz = az - iz[j]
        d2 = max(dx * dx + dy * dy + dz * dz, min_d2)
        geo = math.sqrt(d2)
        dist = geo + extra if has_extra else geo
        den = dist * dist if has_extra else d2
        pre[j] = dmp[j] / den
        gg[j] = _gain2(dx, dy, dz, gx[j], gy[j], gz[j], geo, p, q) if cardioid else 1.0
        ua[j] = dist / air_dr if air_dr > 0.0 else 0.0
        times[j] = dist * spm


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _direct_path(px, py, pz, ax, ay, az, img, has_extra, min_d2, spm, cardioid, p, q, fx, fy,
                 fz, air_dr, pre, gg, ua, times):  # fmt: skip  # pragma: no cover - compiled
    """Image 0 of :func:`_reflection_paths`: the direct path from the true source
    ``p`` to the true microphone ``a`` (no extra path; ``has_extra``: whether the
    reflections have one, which decides how the squared path is formed, as there)."""
    dx = ax - px
    dy = ay - py
    dz = az - pz
    d2 = max(dx * dx + dy * dy + dz * dz, min_d2)
    geo = math.sqrt(d2)
    pre[0] = img[0, 6] / (geo * geo if has_extra else d2)
    if cardioid:
        gg[0] = _gain2(dx, dy, dz, img[0, 0] * fx, img[0, 1] * fy, img[0, 2] * fz, geo, p, q)
    else:
        gg[0] = 1.0
    ua[0] = geo / air_dr if air_dr > 0.0 else 0.0
    times[0] = geo * spm


@njit(cache=True, nogil=True, error_model="numpy", _nrt=False)
def _energies(pre, ua, gg, times, amps, air, cardioid, k_pow2, k_inv, kx, ky, power
              ):  # fmt: skip  # pragma: no cover - compiled
    """One microphone's image energies, elementwise: ``pre`` times the air's gain
    (``np.interp`` on ``air`` at ``ua``, held at its last value) and the directivity's
    (``gg``, when ``cardioid``), times the kernel's energy at the arrival's fraction
    (``np.interp`` on ``kx, ky``); into ``gg``, and ``power`` times the energy before the
    kernel's into ``amps``."""
    air_n = air.size
    nk = kx.size
    one = np.uint64(1)
    for j in range(pre.size):
        amp2 = pre[j]
        if air_n > 0:
            u = ua[j]
            k_air = int(u)
            if k_air >= air_n - 1:
                amp2 = amp2 * air[air_n - 1]
            else:
                w_air = u - k_air
                ka = np.uint64(k_air)  # unsigned indices: no negative-index wrap to test
                amp2 = amp2 * ((1.0 - w_air) * air[ka] + w_air * air[ka + one])
        if cardioid:
            amp2 = amp2 * gg[j]
        t = times[j]
        frac = t - np.floor(t)
        if k_pow2:  # grid k h from 0, h a power of two: the same bits, no search
            ku = np.uint64(min(int(frac * k_inv), nk - 2))
            ke0 = ky[ku]
            ke = ((ky[ku + one] - ke0) * k_inv) * (frac - kx[ku]) + ke0
        else:  # any grid: direct index, then adjust
            k = int(frac * (nk - 1))
            if k > nk - 2:
                k = nk - 2
            while k > 0 and kx[k] > frac:
                k -= 1
            while k < nk - 2 and kx[k + 1] <= frac:
                k += 1
            if frac == kx[k]:
                ke = ky[k]
            else:
                slope = (ky[k + 1] - ky[k]) / (kx[k + 1] - kx[k])
                ke = slope * (frac - kx[k]) + ky[k]
        gg[j] = (power * ke) * amp2
        amps[j] = power * amp2


@njit(cache=True, nogil=True, inline="always")
def _pow2_grid(x):  # pragma: no cover - compiled
    """(True, 1 / h) if ``x`` is ``0, h, 2 h, ...`` exactly with ``h`` a power of two, else
    (False, 0): then ``np.interp``'s segment is ``int(v / h)``, and its slope, a division
    by ``h``, is the same number as a multiplication by ``1 / h``."""
    n = x.size
    if n < 2 or x[0] != 0.0:
        return False, 0.0
    h = x[1]
    m, _ = math.frexp(h)
    if m != 0.5:
        return False, 0.0
    ok = True
    for k in range(n):
        ok &= x[k] == k * h
    return ok, (1.0 / h if ok else 0.0)


@njit(cache=True, nogil=True, error_model="numpy", _nrt=False)
def zone_stats_into(
    sx, sy, sz, m0x, m0y, m0z, m1x, m1y, m1z, fx, fy, fz, par, air, coh, img, g, wbv, kern,
    out, fs, iscr, order,
):  # fmt: skip  # pragma: no cover - compiled (its equivalence to the reference is tested)
    """:func:`zone_stats` with its tables and scratch given: ``par`` needs only the
    scalars (``N_PAR``), ``air`` and ``coh`` are the air and coherence tables
    (:func:`tables`), ``fs`` and ``iscr`` float and int64 scratch of at least
    :func:`scratch_sizes` values (overwritten), ``order`` an arrival-order cache
    (:func:`new_order`; kept per robot by the batched world). No allocation: for callers
    that evaluate many poses (the batched world), with tables shared between them."""
    ok, x0, y0, z0, x1, y1, z1, r0x, r0y, r0z, r1x, r1y, r1z, px, py, pz, cx, cy, cz, extra = (
        zone_geometry(sx, sy, sz, m0x, m0y, m0z, m1x, m1y, m1z, par)
    )
    if not ok:
        return MIC_OUTSIDE
    spm = par[P_SPM]
    delay = par[P_DELAY]
    n_early = int(par[P_NEARLY])
    min_d2 = par[P_MIND2]
    power = par[P_SIGNAL]
    cardioid = par[P_MODE] == 1.0
    p = par[P_P]
    q = 1.0 - p
    window = par[P_WINDOW]
    kx = kern[0]
    ky = kern[1]
    k_pow2, k_inv = _pow2_grid(kx)
    nb = wbv.size
    h0 = fs[0:nb]
    h1 = fs[nb : 2 * nb]
    for b in range(nb):
        h0[b] = 0.0
        h1[b] = 0.0
    e_img0 = 0.0
    e_img1 = 0.0
    e2_0 = 0.0
    e2_1 = 0.0
    it0 = 0.0
    it1 = 0.0
    corr_same = 0.0
    n = img.shape[0]
    air_dr = par[P_AIRDR]
    base = 2 * nb
    amps0 = fs[base : base + n]  # image amplitudes (sqrt of energy without the kernel's)
    amps1 = fs[base + n : base + 2 * n]
    times0 = fs[base + 2 * n : base + 3 * n]  # arrival times (samples)
    times1 = fs[base + 3 * n : base + 4 * n]
    # pass 1, elementwise over the images (no reduction, no lookup: the compiler
    # vectorizes it): each image's path at both microphones, its energy before the air
    # and the kernel, the directivity's gain, the air table's abscissa and the arrival time
    pre0 = fs[base + 4 * n : base + 5 * n]  # damp2 / d2
    pre1 = fs[base + 5 * n : base + 6 * n]
    gg0 = fs[base + 6 * n : base + 7 * n]  # the directivity's energy gain, then the energy
    gg1 = fs[base + 7 * n : base + 8 * n]
    ua0 = fs[base + 8 * n : base + 9 * n]  # dist / air spacing
    ua1 = fs[base + 9 * n : base + 10 * n]
    pts = fs[base + 10 * n : base + 17 * n].reshape((7, n))  # the image points
    _image_points(img, cx, cy, cz, fx, fy, fz, pts)
    _reflection_paths(r0x, r0y, r0z, pts, n, extra, min_d2, spm, cardioid, p, q, air_dr, pre0,
                      gg0, ua0, times0)  # fmt: skip
    _reflection_paths(r1x, r1y, r1z, pts, n, extra, min_d2, spm, cardioid, p, q, air_dr, pre1,
                      gg1, ua1, times1)  # fmt: skip
    _direct_path(px, py, pz, x0, y0, z0, img, extra > 0.0, min_d2, spm, cardioid, p, q, fx, fy,
                 fz, air_dr, pre0, gg0, ua0, times0)  # fmt: skip
    _direct_path(px, py, pz, x1, y1, z1, img, extra > 0.0, min_d2, spm, cardioid, p, q, fx, fy,
                 fz, air_dr, pre1, gg1, ua1, times1)  # fmt: skip
    # pass 2a, elementwise (no sums): the tables' lookups, each image's energy (into gg)
    _energies(pre0, ua0, gg0, times0, amps0, air, cardioid, k_pow2, k_inv, kx, ky, power)
    _energies(pre1, ua1, gg1, times1, amps1, air, cardioid, k_pow2, k_inv, kx, ky, power)
    # pass 2b, in the images' order (the sums as before): the bins and the sums
    for j in range(n):
        e = gg0[j]
        idx, b = _arrival_bin(times0[j], delay, n_early)
        iu = np.uint64(idx)
        bu = np.uint64(b)
        e_img0 += e
        e2_0 += e * e
        h0[bu] += e
        it0 += e * g[iu]
        e_pair = e
        b_pair = b
        i_pair = idx
        e = gg1[j]
        idx, b = _arrival_bin(times1[j], delay, n_early)
        iu = np.uint64(idx)
        bu = np.uint64(b)
        e_img1 += e
        e2_1 += e * e
        h1[bu] += e
        it1 += e * g[iu]
        corr_same += (e_pair * e) * float(abs(b_pair - b) * BIN - abs(i_pair - idx))
    for j in range(n):  # the amplitudes, elementwise
        amps0[j] = math.sqrt(amps0[j])
        amps1[j] = math.sqrt(amps1[j])
    corr_same = corr_same / window
    # coherent images: interference of images closer than the coherence span
    coh_dx = par[P_COHDX]
    # (its sorted copies over pre, gg and ua, which are no longer read: a smaller scratch)
    c0, c1 = coherent_sums(amps0, times0, amps1, times1, n, coh, coh_dx, order, iscr,
                           fs[base + 4 * n : base + 8 * n + 2])  # fmt: skip
    cross0 = 2.0 * c0
    cross1 = 2.0 * c1
    e_img0 += cross0
    e_img1 += cross1
    # lag-weighted image pairs, sum_jl e_j e_l w(bin_j - bin_l), over the occupied bins
    lo = nb
    hi = -1
    for b in range(nb):
        if h0[b] != 0.0 or h1[b] != 0.0:
            if b < lo:
                lo = b
            hi = b
    nw = 0
    while nw < nb and wbv[nw] > 0.0:
        nw += 1
    # as correlations of the histograms at each lag k (w symmetric): contiguous dot
    # products, which the compiler vectorizes, instead of a gather per bin pair
    pair00 = 0.0
    pair11 = 0.0
    pair01 = 0.0
    for k in range(min(nw, hi - lo + 1)):
        c00 = 0.0
        c11 = 0.0
        c01 = 0.0
        c10 = 0.0
        ku = np.uint64(k)  # unsigned indices: no negative-index wrap
        for a in range(np.uint64(lo), np.uint64(hi + 1 - k)):
            c00 += h0[a] * h0[a + ku]
            c11 += h1[a] * h1[a + ku]
            c01 += h0[a] * h1[a + ku]
            c10 += h1[a] * h0[a + ku]
        w = wbv[k]
        if k == 0:
            pair00 += w * c00
            pair11 += w * c11
            pair01 += w * c01
        else:
            pair00 += 2.0 * w * c00
            pair11 += 2.0 * w * c11
            pair01 += w * (c01 + c10)

    tail_scale = tail_scale_at(par, extra, px, py, pz, x0, y0, z0, x1, y1, z1)
    e_tail = par[P_ETAIL] * tail_scale
    noise_amb = par[P_NOISE]
    noise = noise_amb + par[P_SELF]
    it0 = tail_scale * it0
    it1 = tail_scale * it1
    ts2 = tail_scale * tail_scale
    ktt = ts2 * par[P_KTT]
    es0 = e_img0 + e_tail
    es1 = e_img1 + e_tail
    s00 = es0 * es0 + (pair00 - e2_0) + 2.0 * it0 + ktt
    s11 = es1 * es1 + (pair11 - e2_1) + 2.0 * it1 + ktt
    s01 = pair01 + corr_same + it0 + it1 + ktt + ts2 * par[P_P2]
    s01 += par[P_GBAR] * e_tail * e_tail
    d = par[P_DOF]
    c2 = 2.0 / window
    var0 = c2 * (s00 / d + 2.0 * es0 * noise + noise * noise)
    var1 = c2 * (s11 / d + 2.0 * es1 * noise + noise * noise)
    cov = c2 * (s01 / d + par[P_NGBAR] * noise_amb * noise_amb)
    g1 = par[P_GAIN]
    out[0] = es0 + noise
    out[1] = g1 * (es1 + noise)
    out[2] = var0
    out[3] = g1 * cov
    out[4] = g1 * g1 * var1
    return OK
