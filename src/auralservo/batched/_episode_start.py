"""The batched world's new episodes, compiled: every robot being reset in one call.

:func:`start_episodes` does, for each robot, what the per-robot reference
``BatchedWorld._start_reference`` does (tested bit for bit): the teaching pose
(:func:`~auralservo.simulation.driver.teach_pose`, 80 cm in front of the source, Sec.
VI-B) and its microphones, the reference power there (noise and self-noise off, gain
one: ``ScenarioBuild.reference_power``), the noise floors it sets (the SNR's), the desired
energy E* taught at the mean (rho* = 1), and the fast mode's reflection grid (its
nodes sampled when first heard) and relative-covariance table
(:func:`._fast_step.share_table`). One call instead of one per robot: no Python, no
array creation and no dispatch per robot.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..acoustics import _energy_kernels as ek
from . import _fast_step as fk
from . import _kernels as bk


@njit(cache=True, nogil=True, error_model="numpy")
def start_episodes(starts, sources, headings, height, teach_distance, geom, rooms, noise_div,
                   self_gain, par_cat, par_off, img, img_off, g, g_off, wbv, wbv_off, air,
                   air_off, coh, kern, imt, pairs, npair, coef, kbar, acoef, inv_dmax,
                   tables, nx, ny, ginv, rpar, late_ea, halvings, heading_out, fxy_out,
                   par_out, desired_out, grid_out, tab_out
                   ):  # fmt: skip  # pragma: no cover - compiled
    """Robot ``k``'s episode (``starts[k]``, source ``sources[k]`` facing ``headings[k]``,
    in room ``rooms[k]``): its heading's cosine and sine, the source's, its parameters'
    scalars (the noise floor: the reference power divided by ``noise_div[k]`` = 10^(SNR/10),
    inf for none; the self-noise: the reference times ``self_gain``), E* and, when
    ``tables``, its reflection grid (``grid_out[k]``, ``nx x ny`` nodes, NaN but for the
    cells its table's poses sample: :func:`._fast_step._fill_cells`) and its table
    (``tab_out[k]``; else both untouched).

    ``par_cat``/``par_off``: the rooms' whole engine parameters (scalars and tables)
    concatenated; the other tables are the world's (``BatchedWorld._tables``)."""
    off = geom[0]
    out = np.zeros(5)
    for k in range(starts.shape[0]):
        r = rooms[k]
        x, y, th = starts[k, 0], starts[k, 1], starts[k, 2]
        heading_out[k, 0] = math.cos(th)
        heading_out[k, 1] = math.sin(th)
        h = headings[k]
        fx = math.cos(h)
        fy = math.sin(h)
        fxy_out[k, 0] = fx
        fxy_out[k, 1] = fy
        sx, sy = sources[k, 0], sources[k, 1]
        # the teaching pose (driver.teach_pose)
        mx = sx + teach_distance * math.cos(h)
        my = sy + teach_distance * math.sin(h)
        tth = math.atan2(math.sin(h + math.pi), math.cos(h + math.pi))
        tx = mx - off * math.cos(tth)
        ty = my - off * math.sin(tth)
        m = bk._mics(tx, ty, tth, geom[0], geom[1], geom[2])
        room_par = par_cat[par_off[r] : par_off[r + 1]]
        im = img[img_off[r] : img_off[r + 1]]
        gg = g[g_off[r] : g_off[r + 1]]
        wb = wbv[wbv_off[r] : wbv_off[r + 1]]
        ref_par = room_par.copy()
        ref_par[ek.P_NOISE] = 0.0
        ref_par[ek.P_SELF] = 0.0
        ref_par[ek.P_GAIN] = 1.0
        ek.zone_stats(sx, sy, height, m[0], m[1], m[2], m[3], m[4], m[5], fx, fy, 0.0, ref_par,
                      im, gg, wb, kern, out)  # fmt: skip
        reference = (out[0] + out[1]) / 2.0  # ScenarioBuild.reference_power (np.mean)
        full_par = room_par.copy()
        full_par[ek.P_NOISE] = max(reference / noise_div[k], 0.0)
        full_par[ek.P_SELF] = reference * self_gain
        par_out[k, :] = full_par[: ek.N_PAR]
        ek.zone_stats(sx, sy, height, m[0], m[1], m[2], m[3], m[4], m[5], fx, fy, 0.0, full_par,
                      im, gg, wb, kern, out)  # fmt: skip
        desired_out[k] = 0.5 * out[0] + 0.5 * out[1]  # E* taught at the mean, rho* = 1
        if not tables:
            continue
        src = np.array([sx, sy, height])
        near = np.array([tx + off * math.cos(tth), ty + off * math.sin(tth)])
        far = np.array([x + off * math.cos(th), y + off * math.sin(th)])
        grid_out[k, :] = np.nan  # no node sampled yet
        fk.share_table(src, fx, fy, near, far, starts[k], geom, par_out[k],
                       air[air_off[r] : air_off[r + 1]], coh, im, gg, wb, kern, imt, r, coef,
                       acoef, inv_dmax, grid_out, k, nx, ny, ginv, rpar, late_ea, pairs,
                       npair, kbar, halvings, tab_out[k])  # fmt: skip


bk._drop_stale_cache(start_episodes)
