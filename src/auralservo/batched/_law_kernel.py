"""The paper's law over N robots in one compiled call (numba, parallel over robots).

A transcription of :meth:`auralservo.core.servo.Servo.step` for the two-feature task
(ILD + energy, eqs. 40-41) and the ILD-only rotation task (Fig. 3), with the fixed
estimate (Fig. 6), the adaptive gain and the current interaction matrix; the same
operations in the same order, so one robot gets the scalar servo's command (tested).
:func:`law_one` is the per-robot form; :func:`law_batch` and :func:`law_serial` run the
paper's task (ratio ILD + energy) staged over chunks of robots (:func:`_law_chunk`: a
vectorized pass, the exponentials, the saturation), with :func:`law_one`'s commands bit for
bit (tested), and :func:`law_one` for the rest.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

# ILD feature kinds
RATIO = 0
LOG = 1
# tasks
ILD_ENERGY = 0
ILD_ONLY = 1

# indices into the law's parameter vector
L_SPACING = 0
L_OFFSET = 1
L_DEPTH = 2
L_LATERAL = 3
L_G0 = 4  # gain at zero
L_GINF = 5  # gain at infinity
L_GSLOPE = 6  # slope at zero
L_LIN = 7  # |u| limit
L_ANG = 8  # |omega| limit
L_FLOOR = 9  # min_energy
L_ILD = 10  # RATIO or LOG
L_TASK = 11  # ILD_ENERGY or ILD_ONLY
N_LAW = 12

SINGULAR_RATIO = 1e-9
DAMPING_RATIO = 1e-3


@njit(cache=True, nogil=True, error_model="numpy")
def _saturate(u, omega, lin, ang):  # pragma: no cover - compiled
    """``core.law.saturate``: one factor for both, the direction kept."""
    scale = max(abs(u) / lin, abs(omega) / ang)
    if scale <= 1.0:
        return u, omega
    if math.isinf(scale):
        big = max(abs(u), abs(omega))
        u = u / big
        omega = omega / big
        scale = max(abs(u) / lin, abs(omega) / ang)
    return u / scale, omega / scale


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _ratio_row(rho, x, y, d):  # pragma: no cover - compiled
    """The ratio ILD's interaction row at the fixed estimate ``(x, y)`` (eq. 40), before
    the offset: ``(r0, r1, r2)``. Scalars only: the staged law's vectorized pass calls it
    too."""
    den = x * x + y * y + 0.25 * d * d - d * x
    r0 = (2.0 * x * (rho - 1.0) - d * (rho + 1.0)) / den
    r1 = 2.0 * y * (rho - 1.0) / den
    r2 = y * d * (rho + 1.0) / den
    return r0, r1, r2


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _energy_row(a, b, e_left, e_right, e_star, x, y, offset):  # pragma: no cover - compiled
    """The energy feature's row of the 2x2 system and its error (eq. 41, the fixed
    estimate ``(x, y)``), after the ILD row ``(a, b)``: ``(c, dd, err1, scale, frob)``,
    ``scale`` and ``frob`` the system's squared norms the damping and the singularity
    test read. Scalars only: the staged law's vectorized pass calls it too."""
    mean = 0.5 * e_left + 0.5 * e_right
    s_e = min(mean / e_star, 1e12)
    err1 = s_e - 1.0
    l_sq = x * x + y * y
    q0 = 2.0 * s_e * x / l_sq
    q1 = 2.0 * s_e * y / l_sq
    c = q1
    dd = 0.0 - offset * q0
    scale = 0.0
    scale += a * a + b * b
    scale += c * c + dd * dd
    frob = 0.0
    frob += a * a
    frob += b * b
    frob += c * c
    frob += dd * dd
    return c, dd, err1, scale, frob


@njit(cache=True, nogil=True, error_model="numpy")
def law_one(e_left, e_right, rho_star, e_star, law):  # pragma: no cover - compiled
    """(u, omega) for one robot; a zero command wherever the servo stops."""
    if not (math.isfinite(e_left) and math.isfinite(e_right)):
        return 0.0, 0.0  # unheard (a wall hit): the driver's zero command
    floor = law[L_FLOOR]
    if e_left <= floor or e_right <= floor:
        return 0.0, 0.0  # no signal, or a silent channel
    if e_left <= 0.0:
        rho = 1e12 if e_right > 0.0 else 1.0
    else:
        rho = min(max(e_right / e_left, 1e-12), 1e12)
    d = law[L_SPACING]
    if law[L_ILD] == LOG:
        s_ild = math.log(rho)
        err0 = s_ild - math.log(rho_star)
    else:
        err0 = rho - rho_star
    v = rho - 1.0
    sgn = 1.0 if v > 0 else (-1.0 if v < 0 else 0.0)
    x = sgn * law[L_LATERAL]
    y = law[L_DEPTH]
    l1_sq = x * x + y * y + 0.25 * d * d - d * x
    if not l1_sq > 0.0:
        return 0.0, 0.0  # degenerate
    offset = law[L_OFFSET]
    if law[L_ILD] == LOG:
        half = 0.5 * d
        m1 = (x - half) ** 2 + y * y
        m2 = (x + half) ** 2 + y * y
        if not m2 > 0.0:
            return 0.0, 0.0
        inv1 = 1.0 / m1
        inv2 = 1.0 / m2
        r0 = 2.0 * (x - half) * inv1 - 2.0 * (x + half) * inv2
        r1 = 2.0 * y * (inv1 - inv2)
        r2 = d * y * (inv1 + inv2)
    else:
        r0, r1, r2 = _ratio_row(rho, x, y, d)
    a = r1
    b = r2 - offset * r0
    g0 = law[L_G0]
    ginf = law[L_GINF]
    span = g0 - ginf
    if law[L_TASK] == ILD_ONLY:
        # one feature, rotation only: the 1x1 system on dJ/domega
        scale = a * a + b * b
        frob = b * b
        if not math.isfinite(frob) or frob == 0.0:
            q = 0.0
        else:
            if not (math.isfinite(scale) and scale >= frob):
                scale = frob
            mu2 = DAMPING_RATIO * scale
            if b * b > SINGULAR_RATIO * scale:
                q = err0 / b
            else:
                q = b * err0 / (b * b + mu2)
        norm = abs(err0)
        lam = span * math.exp(-law[L_GSLOPE] * norm / span) + ginf
        omega = -lam * q
        if not math.isfinite(omega):
            return 0.0, 0.0
        return _saturate(0.0, omega, law[L_LIN], law[L_ANG])
    if not x * x + y * y > 0.0:
        return 0.0, 0.0  # the energy row is degenerate
    c, dd, err1, scale, frob = _energy_row(a, b, e_left, e_right, e_star, x, y, offset)
    if not math.isfinite(frob) or frob == 0.0:
        s0 = 0.0
        s1 = 0.0
    else:
        if not (math.isfinite(scale) and scale >= frob):
            scale = frob
        mu2 = DAMPING_RATIO * scale
        det = a * dd - b * c
        if abs(det) > SINGULAR_RATIO * scale:
            s0 = (dd * err0 - b * err1) / det
            s1 = (a * err1 - c * err0) / det
        else:
            p = a * a + b * b + mu2
            qq = a * c + b * dd
            r = c * c + dd * dd + mu2
            inv_det = 1.0 / (p * r - qq * qq)
            w0 = (r * err0 - qq * err1) * inv_det
            w1 = (p * err1 - qq * err0) * inv_det
            s0 = a * w0 + c * w1
            s1 = b * w0 + dd * w1
    norm = max(abs(err0), abs(err1))
    lam = span * math.exp(-law[L_GSLOPE] * norm / span) + ginf
    u = -lam * s0
    omega = -lam * s1
    if not (math.isfinite(u) and math.isfinite(omega)):
        return 0.0, 0.0
    return _saturate(u, omega, law[L_LIN], law[L_ANG])


#: Robots per chunk of the staged law (:func:`_law_chunk`).
LAW_CHUNK = 256
# what the staged law's first pass leaves for a robot
_ZERO = 0.0  # the servo stops: a zero command
_SOLVED = 1.0  # the undamped 2x2 solve: the gain and the saturation follow
_SCALAR = 2.0  # anything else (the damped solve, a non-finite norm): law_one, per robot


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _ild_energy_ratio(e_left, e_right, rho_star, e_star, floor, d, lateral, depth, offset
                      ):  # fmt: skip  # pragma: no cover - compiled
    """:func:`law_one`'s two-feature task with the ratio ILD, up to the gain: ``(case, s0,
    s1, norm)``, the case one of ``_ZERO``, ``_SOLVED``, ``_SCALAR``, ``(s0, s1)`` the
    undamped solution, ``norm`` the error's infinity norm, which the gain reads. The same
    operations in the same order as :func:`law_one` where the case is ``_SOLVED``; scalars
    only and no exits (selects), so that :func:`_law_chunk`'s first pass vectorizes."""
    heard = (math.isfinite(e_left) and math.isfinite(e_right) and e_left > floor
             and e_right > floor)  # fmt: skip
    rho = min(max(e_right / e_left, 1e-12), 1e12)
    rho = rho if e_left > 0.0 else (1e12 if e_right > 0.0 else 1.0)
    err0 = rho - rho_star
    v = rho - 1.0
    sgn = 1.0 if v > 0 else (-1.0 if v < 0 else 0.0)
    x = sgn * lateral
    y = depth
    l1_sq = x * x + y * y + 0.25 * d * d - d * x
    r0, r1, r2 = _ratio_row(rho, x, y, d)
    a = r1
    b = r2 - offset * r0
    c, dd, err1, scale, frob = _energy_row(a, b, e_left, e_right, e_star, x, y, offset)
    scale = scale if (math.isfinite(scale) and scale >= frob) else frob
    det = a * dd - b * c
    s0 = (dd * err0 - b * err1) / det
    s1 = (a * err1 - c * err0) / det
    norm = max(abs(err0), abs(err1))
    stop = not heard or not l1_sq > 0.0 or not x * x + y * y > 0.0
    solved = (math.isfinite(frob) and frob != 0.0 and abs(det) > SINGULAR_RATIO * scale
              and math.isfinite(norm))  # fmt: skip
    case = _ZERO if stop else (_SOLVED if solved else _SCALAR)
    return case, s0, s1, norm


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _law_chunk(lo, hi, energies, rho_star, e_star, law, out, sc):  # pragma: no cover - compiled
    """The robots ``lo..hi-1`` of :func:`law_batch`, staged: for the two-feature task with
    the ratio ILD, a vectorized pass up to the gain's exponent
    (:func:`_ild_energy_ratio`), the exponentials (a library call each), then the
    commands and their saturation, elementwise; the robots the pass leaves (and every
    robot of the other tasks) take :func:`law_one`. ``sc``: (4, LAW_CHUNK) scratch."""
    m = hi - lo
    if law[L_TASK] != ILD_ENERGY or law[L_ILD] != RATIO:
        for i in range(lo, hi):
            u, omega = law_one(energies[i, 0], energies[i, 1], rho_star[i], e_star[i], law)
            out[i, 0] = u
            out[i, 1] = omega
        return
    floor = law[L_FLOOR]
    d = law[L_SPACING]
    lateral = law[L_LATERAL]
    depth = law[L_DEPTH]
    offset = law[L_OFFSET]
    g0 = law[L_G0]
    ginf = law[L_GINF]
    span = g0 - ginf
    slope = law[L_GSLOPE]
    lin = law[L_LIN]
    ang = law[L_ANG]
    # views of the chunk, indexed from 0: an index the compiler knows is not negative
    # (an offset one gets a wraparound test, which stops it vectorizing)
    e = energies[lo:hi]
    rs = rho_star[lo:hi]
    es = e_star[lo:hi]
    o = out[lo:hi]
    for k in range(m):  # vectorized: scalars in, selects, no exits
        case, s0, s1, norm = _ild_energy_ratio(e[k, 0], e[k, 1], rs[k], es[k], floor, d,
                                               lateral, depth, offset)  # fmt: skip
        sc[0, k] = case
        sc[1, k] = s0
        sc[2, k] = s1
        sc[3, k] = norm
    for k in range(m):  # the gain: one library exponential per robot
        sc[3, k] = span * math.exp(-slope * sc[3, k] / span) + ginf
    for k in range(m):  # vectorized: the commands and their saturation (law_one's _saturate)
        lam = sc[3, k]
        u = -lam * sc[1, k]
        omega = -lam * sc[2, k]
        scale = max(abs(u) / lin, abs(omega) / ang)
        finite = math.isfinite(u) and math.isfinite(omega)
        keep = scale <= 1.0
        case = sc[0, k]
        case = _SCALAR if (case == _SOLVED and finite and math.isinf(scale)) else case
        ok = case == _SOLVED and finite
        o[k, 0] = (u if keep else u / scale) if ok else 0.0
        o[k, 1] = (omega if keep else omega / scale) if ok else 0.0
        sc[0, k] = case
    for k in range(m):  # the rest, per robot
        if sc[0, k] == _SCALAR:
            i = lo + k
            u, omega = law_one(energies[i, 0], energies[i, 1], rho_star[i], e_star[i], law)
            out[i, 0] = u
            out[i, 1] = omega


@njit(cache=True, parallel=True, nogil=True, error_model="numpy")
def law_batch(energies, rho_star, e_star, law, out):  # pragma: no cover - compiled
    """``out[i] = (u, omega)`` of robot ``i`` for its energies ``(n, 2)`` (left, right):
    :func:`law_one`'s commands, in chunks over the threads (:func:`_law_chunk`)."""
    n = energies.shape[0]
    for ch in prange((n + LAW_CHUNK - 1) // LAW_CHUNK):
        sc = np.empty((4, LAW_CHUNK))
        _law_chunk(ch * LAW_CHUNK, min(n, (ch + 1) * LAW_CHUNK), energies, rho_star, e_star,
                   law, out, sc)  # fmt: skip


@njit(cache=True, nogil=True, error_model="numpy")
def law_serial(energies, rho_star, e_star, law, out):  # pragma: no cover - compiled
    """:func:`law_batch` on the calling thread (one thread: no hand-over to a worker)."""
    n = energies.shape[0]
    sc = np.empty((4, LAW_CHUNK))
    for lo in range(0, n, LAW_CHUNK):
        _law_chunk(lo, min(n, lo + LAW_CHUNK), energies, rho_star, e_star, law, out, sc)


@njit(cache=True, nogil=True)
def first_bad_desired(rho_star, e_star):  # pragma: no cover - compiled
    """0 if every robot's rho* and E* are finite and > 0, else 1 (an E*) or 2 (a rho*):
    the check of ``BatchedServo.commands`` in one call (its NumPy form had taken about
    40 us a call, whatever the number of robots)."""
    for i in range(e_star.shape[0]):
        if not (math.isfinite(e_star[i]) and e_star[i] > 0.0):
            return 1
    for i in range(rho_star.shape[0]):
        if not (math.isfinite(rho_star[i]) and rho_star[i] > 0.0):
            return 2
    return 0
