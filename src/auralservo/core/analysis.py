"""Analysis tools of the paper: kernels S* (eqs. 22-23, 37, 39), the Lyapunov condition
f(Z) of eq. (21) and the determinant of eq. (42)."""

from __future__ import annotations

import numpy as np
from scipy.linalg import null_space

from .interaction import energy_row, ild_from_geometry, ild_row

__all__ = [
    "exact_interaction_matrix",
    "kernel",
    "ild_kernel",
    "energy_kernel",
    "combined_kernel",
    "lyapunov_f",
    "determinant",
    "paper_determinant",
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

    The paper's last term reads d^2 (1 + y_s y-hat), which mixes units; it is kept as
    printed (lengths in metres), so check conclusions drawn from it numerically.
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
