"""Compiled per-step outputs of the vector environment (numba): its actions, observations,
rewards, ends and ground truth in one pass over the robots.

The formulas are :mod:`.spaces`' (``observe``, ``reward``) and the batched world's
``truth``, written per robot so that a step of N robots is one compiled call instead of
some forty NumPy calls (each a few microseconds, whatever N: at N = 64 they had cost five
times the world's own step). ``tests/test_gym_step_kernel.py`` checks them against those
NumPy forms, NaN, zero and out-of-range energies included.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _clip(x, lo, hi):  # pragma: no cover - compiled
    """``np.clip`` of one value: NaN stays NaN."""
    if x != x:
        return x
    return min(max(x, lo), hi)


@njit(cache=True, nogil=True, error_model="numpy")
def actions_into(actions, lin, ang, ended, out):  # pragma: no cover - compiled
    """``out`` = the actions (n, 2) clipped to +-(``lin``, ``ang``), zero where ``ended``;
    False (``out`` partly written) if an action is not finite."""
    for i in range(actions.shape[0]):
        u = actions[i, 0]
        w = actions[i, 1]
        if not (math.isfinite(u) and math.isfinite(w)):
            return False
        if ended[i]:
            out[i, 0] = 0.0
            out[i, 1] = 0.0
        else:
            out[i, 0] = min(max(u, -lin), lin)
            out[i, 1] = min(max(w, -ang), ang)
    return True


@njit(cache=True, nogil=True, error_model="numpy")
def observe_into(energies, desired, command, last, include_energies, include_command,
                 ln_rho_max, ratio_max, energy_max, obs):  # fmt: skip  # pragma: no cover
    """``spaces.observe`` into ``obs`` (n, size) float32, with its clips (``spaces.LN_RHO_MAX``,
    ``ENERGY_RATIO_MAX``, ``ENERGY_MAX``: arguments, so that a compiled copy cached on disk
    never holds old values); ``last`` ((n, size), or (0, size) for none): the rows
    repeated for robots that heard nothing (non-finite energies)."""
    has_last = last.shape[0] == obs.shape[0]
    for i in range(energies.shape[0]):
        left = energies[i, 0]
        right = energies[i, 1]
        if has_last and not (math.isfinite(left) and math.isfinite(right)):
            for k in range(obs.shape[1]):
                obs[i, k] = last[i, k]
            continue
        obs[i, 0] = _clip(np.log(right) - np.log(left), -ln_rho_max, ln_rho_max)
        obs[i, 1] = _clip((0.5 * left + 0.5 * right) / desired[i], 0.0, ratio_max)
        k = 2
        if include_energies:
            obs[i, 2] = _clip(left, 0.0, energy_max)
            obs[i, 3] = _clip(right, 0.0, energy_max)
            k = 4
        if include_command:
            obs[i, k] = command[i, 0]
            obs[i, k + 1] = command[i, 1]


@njit(cache=True, nogil=True, error_model="numpy")
def outcomes_into(pose, source, offset, status, collision, timeout, ended, steps, limit, dt,
                  desired_distance, bearing_weight, wall_penalty, reward, terminated,
                  truncated, distance, bearing):  # fmt: skip  # pragma: no cover - compiled
    """Per robot: the ground truth (``BatchedWorld.truth``: distance from the microphone
    midpoint to the source, bearing in [-pi, pi]), the ends (``status`` equal to
    ``collision``: terminated, to ``timeout``: truncated; a robot ``ended`` at the last
    step is starting again: neither) and ``spaces.reward`` (0 for those robots); returns
    how many robots ended."""
    n_end = 0
    for i in range(pose.shape[0]):
        th = pose[i, 2]
        mx = pose[i, 0] + offset * np.cos(th)
        my = pose[i, 1] + offset * np.sin(th)
        dx = source[i, 0] - mx
        dy = source[i, 1] - my
        b = np.arctan2(dy, dx) - th
        b = np.arctan2(np.sin(b), np.cos(b))
        d = np.hypot(dx, dy)
        distance[i] = d
        bearing[i] = b
        s = 0 if ended[i] else status[i]
        hit = s == collision
        terminated[i] = hit
        truncated[i] = s == timeout
        n_end += 1 if (hit or s == timeout) else 0
        if ended[i]:
            reward[i] = 0.0
            continue
        cost = np.abs(d - desired_distance) / desired_distance
        cost = cost + bearing_weight * np.abs(b) / math.pi
        left = max((limit - steps[i]) * dt, 0.0)
        reward[i] = -dt * cost - (1.0 if hit else 0.0) * (wall_penalty + left * cost)
    return n_end
