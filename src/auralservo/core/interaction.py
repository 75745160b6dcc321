"""Interaction matrices of the ILD and of the energy, and the robot Jacobian.

All rows are expressed in the paper's microphone frame F_m, acting on the microphone
velocity v = (v_x, v_y, omega_z) (eq. 2), with x_M towards the right microphone M1.
"""

from __future__ import annotations

import math

import numpy as np

from .geometry import MicPair

__all__ = [
    "ild_from_geometry",
    "ild_row",
    "SPEED_OF_SOUND",
    "ITD_UNIT",
    "itd_from_geometry",
    "itd_row",
    "exact_itd_interaction",
    "log_ild_row",
    "exact_log_ild_interaction",
    "energy_row",
    "exact_ild_interaction",
    "exact_energy_interaction",
    "robot_jacobian",
    "apply_robot_jacobian",
]

Row = tuple[float, float, float]

#: Speed of sound in air, m/s (the value the acoustic engines use).
SPEED_OF_SOUND = 343.0
#: The ITD feature's unit, seconds: s_tau is the ITD in milliseconds.
ITD_UNIT = 1e-3


def ild_from_geometry(x_s: float, y_s: float, spacing: float) -> float:
    """rho = l2^2 / l1^2 of eqs. (10) and (12) for a source at (x_s, y_s) in F_m."""
    half = 0.5 * spacing
    l1_sq = (x_s - half) ** 2 + y_s**2
    l2_sq = (x_s + half) ** 2 + y_s**2
    return l2_sq / l1_sq


def ild_row(rho: float, x: float, y: float, spacing: float) -> Row:
    """Row of L_rho, eq. (16), or of its approximation L_rho-hat, eq. (17), at point (x, y).

    The common denominator l^2 + d^2/4 - d x equals l1^2, the squared distance from the
    point to M1; it vanishes only when the point sits on M1. The caller checks it.
    """
    d = spacing
    den = x * x + y * y + 0.25 * d * d - d * x
    return (
        (2.0 * x * (rho - 1.0) - d * (rho + 1.0)) / den,
        2.0 * y * (rho - 1.0) / den,
        y * d * (rho + 1.0) / den,
    )


def log_ild_row(x: float, y: float, spacing: float) -> Row:
    """Row of the interaction matrix of s = ln rho = ln l2^2 - ln l1^2 at the point (x, y).

    Derived for ln rho itself with the kinematics of eq. (14): d(l_i^2)/dt is
    2 (x -+ d/2) x_dot + 2 y y_dot with x_dot = -v_x + omega y, y_dot = -v_y - omega x, so

        L_ln_rho = [ 2 (x - d/2) / l1^2 - 2 (x + d/2) / l2^2,
                     2 y / l1^2 - 2 y / l2^2,
                     d y (1 / l1^2 + 1 / l2^2) ].

    At the true source it equals L_rho / rho (eq. 16); at an estimate it does not depend on
    the measured rho, unlike L_rho-hat of eq. (17), so mirrored estimates give exactly
    mirrored rows. The caller checks that neither l1^2 nor l2^2 vanishes.
    """
    half = 0.5 * spacing
    l1_sq = (x - half) ** 2 + y * y
    l2_sq = (x + half) ** 2 + y * y
    inv1, inv2 = 1.0 / l1_sq, 1.0 / l2_sq
    return (
        2.0 * (x - half) * inv1 - 2.0 * (x + half) * inv2,
        2.0 * y * (inv1 - inv2),
        spacing * y * (inv1 + inv2),
    )


def itd_from_geometry(x_s: float, y_s: float, spacing: float, c: float = SPEED_OF_SOUND) -> float:
    """tau = (l2 - l1) / c, seconds, for a source at (x_s, y_s) in F_m.

    The sign convention: tau is the delay of the left microphone M2 behind the right one
    M1 (x_M points to M1, DESIGN 2). A source on the right (x_s > 0) is nearer M1, so it
    reaches M2 later and tau > 0, the same side convention as rho > 1 and x-hat > 0. Its
    magnitude never exceeds d / c.
    """
    half = 0.5 * spacing
    l1 = math.hypot(x_s - half, y_s)
    l2 = math.hypot(x_s + half, y_s)
    return (l2 - l1) / c


def itd_row(x: float, y: float, spacing: float, c: float = SPEED_OF_SOUND,
            unit: float = ITD_UNIT) -> Row:
    """Row of the interaction matrix of s_tau = tau / unit at the point (x, y) of F_m.

    With the kinematics of eq. (14), x_dot = -v_x + omega y and y_dot = -v_y - omega x,
    d l1/dt = (-(x - d/2) v_x - y v_y - (d/2) y omega) / l1 and
    d l2/dt = (-(x + d/2) v_x - y v_y + (d/2) y omega) / l2, so tau = (l2 - l1) / c gives

        L_tau = (1 / c) [ (x - d/2) / l1 - (x + d/2) / l2,
                          y / l1 - y / l2,
                          (d / 2) y (1 / l1 + 1 / l2) ],

    divided by ``unit``. At the true source this is exact; at an estimate (x-hat, y-hat)
    it is the approximated row, the analogue of eq. (17). It does not depend on the
    measured value. The caller checks that neither l1 nor l2 vanishes.
    """
    half = 0.5 * spacing
    l1 = math.hypot(x - half, y)
    l2 = math.hypot(x + half, y)
    k = 1.0 / (c * unit)
    return (
        k * ((x - half) / l1 - (x + half) / l2),
        k * (y / l1 - y / l2),
        k * half * y * (1.0 / l1 + 1.0 / l2),
    )


def energy_row(energy: float, x: float, y: float) -> Row:
    """Row of L_E, eq. (35), or of L_E-hat, eq. (36), for the energy value ``energy``.

    Pass the normalised energy E_M / E* to get the row of the normalised feature.
    """
    l_sq = x * x + y * y
    return (2.0 * energy * x / l_sq, 2.0 * energy * y / l_sq, 0.0)


def exact_ild_interaction(x_s: float, y_s: float, spacing: float) -> np.ndarray:
    """Exact 1x3 L_rho of eq. (16) for a known source position (x_s, y_s) in F_m."""
    rho = ild_from_geometry(x_s, y_s, spacing)
    return np.array([ild_row(rho, x_s, y_s, spacing)])


def exact_log_ild_interaction(x_s: float, y_s: float, spacing: float) -> np.ndarray:
    """Exact 1x3 interaction matrix of ln rho for a known source position (x_s, y_s) in F_m."""
    return np.array([log_ild_row(x_s, y_s, spacing)])


def exact_itd_interaction(x_s: float, y_s: float, spacing: float, c: float = SPEED_OF_SOUND,
                          unit: float = ITD_UNIT) -> np.ndarray:
    """Exact 1x3 interaction matrix of s_tau = tau / unit for a known source (x_s, y_s) in F_m."""
    return np.array([itd_row(x_s, y_s, spacing, c, unit)])


def exact_energy_interaction(x_s: float, y_s: float, energy: float) -> np.ndarray:
    """Exact 1x3 L_E of eq. (35) for energy E = K / l^2 at the midpoint M."""
    return np.array([energy_row(energy, x_s, y_s)])


def robot_jacobian(mics: MicPair) -> np.ndarray:
    """J_r mapping (u, omega) to the microphone velocity (v_x, v_y, omega_z) in F_m.

    With the midpoint M a signed distance D_x ahead of the wheel axis, M moves at
    u forward and D_x omega to the left, i.e. v_x = -D_x omega along x_M (the right).
    The paper's eq. (5) has +D_x, which holds for a midpoint lying D_x behind the axis.
    """
    return np.array([[0.0, -mics.offset], [1.0, 0.0], [0.0, 1.0]])


def apply_robot_jacobian(row: Row, offset: float) -> tuple[float, float]:
    """One row of J = L J_r (eq. 4) as (dJ/du, dJ/domega), without building matrices."""
    return row[1], row[2] - offset * row[0]
