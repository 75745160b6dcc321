"""Analysis tools of the paper: kernels S* (eqs. 22-23, 37, 39), the Lyapunov condition
f(Z) of eq. (21) and the determinant of eq. (42)."""

from __future__ import annotations

import numpy as np
from scipy.linalg import null_space

from .features import Measurement
from .interaction import apply_robot_jacobian, energy_row, ild_from_geometry, ild_row
from .servo import Servo

__all__ = [
    "exact_interaction_matrix",
    "kernel",
    "ild_kernel",
    "energy_kernel",
    "combined_kernel",
    "lyapunov_f",
    "determinant",
    "paper_determinant",
    "closed_loop_eigenvalues",
    "stability_margin",
]


def exact_interaction_matrix(
    features: tuple[str, ...], x_s: float, y_s: float, spacing: float, energy: float = 1.0
) -> np.ndarray:
    """Exact L (k x 3) for ``features`` in ("ild", "energy") at a known source (x_s, y_s)."""
    rows = []
    for name in features:
        if name == "ild":
            rows.append(ild_row(ild_from_geometry(x_s, y_s, spacing), x_s, y_s, spacing))
        elif name == "energy":
            rows.append(energy_row(energy, x_s, y_s))
        else:
            raise ValueError(f"unknown feature {name!r}; use 'ild' or 'energy'")
    return np.array(rows)


def kernel(matrix: np.ndarray, rcond: float | None = None) -> np.ndarray:
    """Orthonormal basis of Ker L (eq. 22): the motions that leave the features unchanged."""
    return null_space(np.atleast_2d(matrix), rcond=rcond)


def ild_kernel(x_s: float, y_s: float, spacing: float) -> np.ndarray:
    """The two columns of S* of eq. (23) (3 x 2): circular motion, and translation along C."""
    rho = ild_from_geometry(x_s, y_s, spacing)
    d = spacing
    a = d * (rho + 1.0) + 2.0 * x_s * (1.0 - rho)
    return np.array([[y_s * d * (1.0 + rho), 2.0 * y_s * (rho - 1.0)], [0.0, a], [a, 0.0]])


def energy_kernel(x_s: float, y_s: float) -> np.ndarray:
    """S* of eq. (37) (3 x 2): a pure rotation, and the circle of radius l about the source."""
    return np.array([[0.0, -y_s], [0.0, x_s], [1.0, 0.0]])


def combined_kernel(x_s: float, y_s: float) -> np.ndarray:
    """S* of eq. (39) (3 x 1): circular motion about the source with a fixed orientation."""
    return np.array([[y_s], [-x_s], [1.0]])


def lyapunov_f(
    z: float | np.ndarray, x_s: float, y_s: float, x_hat: float, y_hat: float, spacing: float
) -> float | np.ndarray:
    """f(Z) of eq. (21) as printed, with Z = (rho - 1) / (rho + 1); stability needs f > 0.

    It is L_rho L-hat_rho^T (eqs. 16-17) up to a positive factor, for the 3-D twist
    (v_x, v_y, omega_z): the term d^2 (1 + y_s y-hat) adds the translational part d^2 to
    the rotational part d^2 y_s y-hat, so its units mix m/s and rad/s as the twist does.
    The paper's claim that f > 0 whenever the signs of x-hat and y-hat match those of x_s
    and y_s does not hold for sources far to the side (tests/test_analysis.py). For the
    2-DOF robot the condition that matters is :func:`closed_loop_eigenvalues`.
    """
    d = spacing
    return (
        z**2 * (4.0 * y_s * y_hat + 4.0 * x_s * x_hat)
        - 2.0 * z * d * (x_s + x_hat)
        + d**2 * (1.0 + y_s * y_hat)
    )


def determinant(
    energy: float, rho: float, x_hat: float, y_hat: float, spacing: float, offset: float
) -> float:
    """det J-hat of the combined task with the REP-103 J_r (offset = D_x, ahead > 0).

    It is eq. (42) with D_x replaced by -D_x: proportional to (-D_x - y-hat), so it never
    vanishes for y-hat > 0 when the microphones are ahead of the wheel axis.
    """
    return paper_determinant(energy, rho, x_hat, y_hat, spacing, -offset)


def paper_determinant(
    energy: float, rho: float, x_hat: float, y_hat: float, spacing: float, offset: float
) -> float:
    """Eq. (42) as printed (the paper's J_r of eq. 5): singular at y-hat = D_x."""
    d = spacing
    l_sq = x_hat**2 + y_hat**2
    den = l_sq + d * d / 4.0 - d * x_hat
    return 2.0 * energy * y_hat * d * (offset - y_hat) * (1.0 + rho) / (l_sq * den)


def closed_loop_eigenvalues(
    servo: Servo, x_s: float, y_s: float, desired_distance: float = 0.8
) -> np.ndarray:
    """Eigenvalues of J J-hat^+ for a static source at (x_s, y_s) in F_m (free field).

    Near a pose, the error of the law q_dot = -lambda J-hat^+ e evolves as
    e_dot = -lambda J J-hat^+ e, with J the true Jacobian (exact rows at the source,
    eqs. 16 and 35, times J_r) and J-hat the servo's (rows at its estimate, eq. 41). The
    error decays locally when every eigenvalue has a positive real part: the 2-DOF
    condition that replaces eq. (21) for this robot. The energy feature's value is
    (l* / l)^2, the free-field E / E* for E* taught at ``desired_distance``.
    """
    mics = servo.mics
    d, offset = mics.spacing, mics.offset
    rho = ild_from_geometry(x_s, y_s, d)
    half = 0.5 * d
    l1_sq, l2_sq = (x_s - half) ** 2 + y_s**2, (x_s + half) ** 2 + y_s**2
    # E_M / E* = ((1/l1^2 + 1/l2^2) / 2) l*^2, with E* = 1 / l*^2 for a unit source
    energy = 0.5 * (1.0 / l1_sq + 1.0 / l2_sq) * desired_distance**2
    m = Measurement(1.0, rho)  # energies up to a factor: rho is what the estimate reads
    features = servo.task.features
    values = []
    for f in features:
        if f.key == "energy":
            values.append(energy)
        else:
            values.append(f.value(m))
    est = servo.estimate.estimate(rho, d)
    dofs = servo.task.dofs
    cols = [("u", "omega").index(q) for q in dofs]

    def jac(x: float, y: float) -> np.ndarray:
        rows = [apply_robot_jacobian(f.interaction(v, x, y, d), offset)
                for f, v in zip(features, values)]  # fmt: skip
        return np.array(rows)[:, cols]

    j_true, j_hat = jac(x_s, y_s), jac(est.x, est.y)
    return np.linalg.eigvals(j_true @ np.linalg.pinv(j_hat))


def stability_margin(
    servo: Servo, xs: np.ndarray, ys: np.ndarray, desired_distance: float = 0.8
) -> np.ndarray:
    """The smallest real part of :func:`closed_loop_eigenvalues` over a grid of source
    positions (x_s, y_s) in F_m; positive where the law is locally stable. Shape
    ``(len(ys), len(xs))``; NaN where the source sits on a microphone."""
    out = np.full((len(ys), len(xs)), np.nan)
    for i, y in enumerate(ys):
        for j, x in enumerate(xs):
            try:
                ev = closed_loop_eigenvalues(servo, float(x), float(y), desired_distance)
            except (ZeroDivisionError, np.linalg.LinAlgError):
                continue
            if np.all(np.isfinite(ev)):
                out[i, j] = float(np.min(ev.real))
    return out
