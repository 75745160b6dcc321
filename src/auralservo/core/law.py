"""The control law q_dot = -lambda J^+ e (eqs. 6 and 40) on small dense systems.

Tasks here have at most three features and two inputs, so the law is written in closed form
on plain floats: it costs microseconds, and every path returns finite numbers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from .checks import positive

__all__ = ["Command", "VelocityLimits", "Solution", "solve", "saturate", "clip", "SATURATIONS"]

#: A square J whose |det| falls below this fraction of ||J||_F^2 is treated as singular.
SINGULAR_RATIO = 1e-9
#: Damping mu^2, as a fraction of ||J||_F^2, of the damped least squares used when singular.
DAMPING_RATIO = 1e-3


class Command(NamedTuple):
    """A velocity command in REP-103: u forward (m/s), omega counter-clockwise (rad/s)."""

    u: float
    omega: float


@dataclass(frozen=True)
class VelocityLimits:
    """Bounds on |u| (m/s) and |omega| (rad/s); saturation scales both to keep the direction."""

    linear: float = 0.5
    angular: float = 1.0

    def __post_init__(self) -> None:
        for name in ("linear", "angular"):
            value = positive(f"{name} velocity limit", getattr(self, name))
            object.__setattr__(self, name, value)


class Solution(NamedTuple):
    """Result of :func:`solve`: the input, det(J) (or J J^T, J^T J), rank, and damping flag."""

    q: tuple[float, ...]
    determinant: float
    rank: int
    damped: bool


def solve(
    jacobian: tuple[tuple[float, ...], ...],
    error: tuple[float, ...],
    scale: float | None = None,
) -> Solution:
    """J^+ e for a k x n Jacobian with k in {1, 2, 3} and n in {1, 2}.

    Square systems use the inverse (eq. 40); wide ones the minimum-norm pseudo-inverse;
    tall ones least squares. A square J is near-singular when |det J| falls below
    :data:`SINGULAR_RATIO` times ``scale``, the squared Frobenius norm of the task's whole
    Jacobian before its inputs were selected (by default, that of ``jacobian``). Then
    damped least squares, J^T (J J^T + mu^2 I)^-1 e with mu^2 = :data:`DAMPING_RATIO`
    ``scale``, keeps the answer finite and ``damped=True`` reports it. The 1x1 system of a
    one-input task is checked in the same way: j^2 against ``scale``.
    """
    k, n = len(jacobian), len(jacobian[0])
    frob = 0.0
    for row in jacobian:
        for v in row:
            frob += v * v
    if not math.isfinite(frob) or frob == 0.0:
        return Solution((0.0,) * n, 0.0, 0, True)
    if scale is None or not (math.isfinite(scale) and scale >= frob):
        scale = frob
    mu2 = DAMPING_RATIO * scale
    if k == 1 and n == 1:
        j, e = jacobian[0][0], error[0]
        if j * j > SINGULAR_RATIO * scale:
            return Solution((e / j,), j, 1, False)
        return Solution((j * e / (j * j + mu2),), j, 0, True)
    if k == 2 and n == 2:
        (a, b), (c, d) = jacobian
        det = a * d - b * c
        if abs(det) > SINGULAR_RATIO * scale:
            e0, e1 = error
            return Solution(((d * e0 - b * e1) / det, (a * e1 - c * e0) / det), det, 2, False)
        # Damped least squares: J^T (J J^T + mu^2 I)^-1 e.
        p, q, r = a * a + b * b + mu2, a * c + b * d, c * c + d * d + mu2
        inv_det = 1.0 / (p * r - q * q)
        e0, e1 = error
        w0 = (r * e0 - q * e1) * inv_det
        w1 = (p * e1 - q * e0) * inv_det
        return Solution((a * w0 + c * w1, b * w0 + d * w1), det, 1, True)
    if k == 1:  # 1 x 2: minimum-norm pseudo-inverse J^T / (J J^T)
        row, e = jacobian[0], error[0]
        return Solution(tuple(v * e / frob for v in row), frob, 1, False)
    if n == 2:  # k x 2, k >= 3: least squares (J^T J)^-1 J^T e, damped when near rank 1
        p = sum(r[0] * r[0] for r in jacobian)
        q = sum(r[0] * r[1] for r in jacobian)
        r2 = sum(r[1] * r[1] for r in jacobian)
        g0 = sum(r[0] * e for r, e in zip(jacobian, error, strict=True))
        g1 = sum(r[1] * e for r, e in zip(jacobian, error, strict=True))
        det = p * r2 - q * q
        damped = not det > SINGULAR_RATIO * scale * scale
        if damped:
            p, r2 = p + mu2, r2 + mu2
            det = p * r2 - q * q
        return Solution(((r2 * g0 - q * g1) / det, (p * g1 - q * g0) / det), det,
                        1 if damped else 2, damped)  # fmt: skip
    # 2 x 1: least squares (J^T J)^-1 J^T e
    return Solution(
        (sum(r[0] * e for r, e in zip(jacobian, error, strict=True)) / frob,), frob, 1, False
    )


def saturate(u: float, omega: float, limits: VelocityLimits) -> tuple[Command, bool]:
    """Scale (u, omega) by one factor so both are within limits; returns (command, saturated).

    The direction of (u, omega) is kept even when the ratio to the limits overflows.
    """
    scale = max(abs(u) / limits.linear, abs(omega) / limits.angular)
    if scale <= 1.0:
        return Command(u, omega), False
    if math.isinf(scale):  # e.g. u ~ 1e306 against a limit of 1e-3: normalise first
        big = max(abs(u), abs(omega))
        u, omega = u / big, omega / big
        scale = max(abs(u) / limits.linear, abs(omega) / limits.angular)
    return Command(u / scale, omega / scale), True


def clip(u: float, omega: float, limits: VelocityLimits) -> tuple[Command, bool]:
    """Clip u and omega each to its own limit; returns (command, saturated).

    Unlike :func:`saturate`, a large forward speed does not scale the turn rate down: with
    the source nearly behind, the robot still turns at up to the angular limit while it
    drives, so the paper's passive front/back recovery works (DESIGN, front/back).
    """
    cu = min(limits.linear, max(-limits.linear, u))
    co = min(limits.angular, max(-limits.angular, omega))
    return Command(cu, co), (cu != u or co != omega)


#: Saturations by name: ``"scale"`` keeps the command's direction (:func:`saturate`),
#: ``"clip"`` clips each input to its limit (:func:`clip`).
SATURATIONS = {"scale": saturate, "clip": clip}
