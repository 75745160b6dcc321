"""Analysis tools: kernels (eqs. 23, 37, 39), f(Z) of eq. (21), the determinant (42)."""

import math

import numpy as np
import pytest

import auralservo as asv
from auralservo.core.analysis import (
    combined_kernel,
    determinant,
    energy_kernel,
    exact_interaction_matrix,
    ild_kernel,
    kernel,
    lyapunov_f,
    paper_determinant,
)
from auralservo.core.interaction import ild_from_geometry, ild_row

D = 0.31


def random_sources(n, seed):
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(-4, 4, n), rng.uniform(0.2, 4, n)])


@pytest.mark.parametrize(("x_s", "y_s"), random_sources(20, 1))
def test_paper_kernels_annihilate_the_exact_interaction_matrices(x_s, y_s):
    L_rho = exact_interaction_matrix(("ild",), x_s, y_s, D)
    L_e = exact_interaction_matrix(("energy",), x_s, y_s, D, energy=2.5)
    L_both = exact_interaction_matrix(("ild", "energy"), x_s, y_s, D, energy=2.5)
    scale = np.abs(L_rho).max()
    assert np.allclose(L_rho @ ild_kernel(x_s, y_s, D), 0, atol=1e-12 * scale * 10)
    assert np.allclose(L_e @ energy_kernel(x_s, y_s), 0, atol=1e-12)
    assert np.allclose(L_both @ combined_kernel(x_s, y_s), 0, atol=1e-12)
    # and their dimensions are those of the numerical kernels
    assert kernel(L_rho).shape[1] == 2 == np.linalg.matrix_rank(ild_kernel(x_s, y_s, D))
    assert kernel(L_both).shape[1] == 1


def test_combined_kernel_is_a_circle_about_the_source():
    """Eq. (39): moving along S* keeps the distance and the bearing."""
    x_s, y_s = 0.4, 1.3
    v = combined_kernel(x_s, y_s)[:, 0]
    # Velocity of the source in F_m under (v_x, v_y, omega), eq. (14).
    x_dot = -v[0] + v[2] * y_s
    y_dot = -v[1] - v[2] * x_s
    assert x_s * x_dot + y_s * y_dot == pytest.approx(0.0, abs=1e-15)  # distance constant
    assert y_s * x_dot - x_s * y_dot == pytest.approx(0.0, abs=1e-15)  # bearing constant


def test_lyapunov_f_is_the_product_of_exact_and_estimated_ild_rows():
    """f(Z) = L_rho . L_rho-hat^T scaled by l1^2 l1-hat^2 / (rho + 1)^2 (eq. 21)."""
    rng = np.random.default_rng(3)
    for x_s, y_s in random_sources(50, 2):
        x_h, y_h = rng.uniform(-2, 2), rng.uniform(0.1, 2)
        rho = ild_from_geometry(x_s, y_s, D)
        z = (rho - 1) / (rho + 1)
        exact = np.array(ild_row(rho, x_s, y_s, D))
        est = np.array(ild_row(rho, x_h, y_h, D))
        den = (x_s - D / 2) ** 2 + y_s**2
        den_h = (x_h - D / 2) ** 2 + y_h**2
        product = exact @ est * den * den_h / (rho + 1) ** 2
        assert lyapunov_f(z, x_s, y_s, x_h, y_h, D) == pytest.approx(product, rel=1e-9)


def test_lyapunov_f_is_positive_with_exact_parameters():
    for x_s, y_s in random_sources(200, 4):
        rho = ild_from_geometry(x_s, y_s, D)
        assert lyapunov_f((rho - 1) / (rho + 1), x_s, y_s, x_s, y_s, D) > 0


def test_paper_sign_condition_is_not_sufficient_for_lateral_sources():
    """Eq. (21)'s claim "f > 0 when the signs of x-hat, y-hat match" fails for sources far
    to the side: a counter-example with matching signs and the paper's fixed estimate."""
    x_s, y_s, x_h, y_h = 3.5, 0.3, 1.0, 1.0
    rho = ild_from_geometry(x_s, y_s, D)
    assert np.sign(rho - 1) == np.sign(x_s) == np.sign(x_h) and y_h * y_s > 0
    assert lyapunov_f((rho - 1) / (rho + 1), x_s, y_s, x_h, y_h, D) < 0


def test_determinant_matches_the_servo_jacobian_and_eq42_with_the_offset_sign_flipped():
    mics = asv.MicPair(spacing=D, offset=0.3)
    servo = asv.Servo(mics)
    servo.set_desired(rho=1.0, energy=1.0)
    for left, right in [(1.0, 1.7), (2.0, 0.4), (0.3, 0.31)]:
        step = servo.step(left=left, right=right)
        rho, s_e = step.features
        x_h, y_h = step.estimate
        assert step.determinant == pytest.approx(
            determinant(s_e, rho, x_h, y_h, D, mics.offset), rel=1e-12
        )
        assert determinant(s_e, rho, x_h, y_h, D, 0.3) == pytest.approx(
            paper_determinant(s_e, rho, x_h, y_h, D, -0.3), rel=1e-12
        )
    # eq. (42) as printed vanishes at y-hat = D_x; with the REP-103 J_r it does not
    assert paper_determinant(1.0, 1.5, 1.0, 0.3, D, 0.3) == 0.0
    assert abs(determinant(1.0, 1.5, 1.0, 0.3, D, 0.3)) > 0.1


def test_unknown_feature_is_rejected():
    with pytest.raises(ValueError, match="unknown feature"):
        exact_interaction_matrix(("itd",), 1.0, 1.0, D)


def test_kernel_of_a_generic_row_has_dimension_two():
    assert kernel(np.array([1.0, 2.0, math.pi])).shape == (3, 2)


# -- the 2-DOF condition: eigenvalues of J J-hat^+ ---------------------------------------
def _servo_for(task: str, estimate=None):
    import auralservo as asv

    s = asv.Servo(asv.MicPair(), task=task, estimate=estimate or asv.FixedEstimate())
    s.set_desired(rho=1.0, energy=1.0)
    return s


def test_eigenvalue_condition_predicts_whether_the_orientation_error_shrinks():
    # For the ILD-only rotation task J J-hat^+ is a scalar: the error decays iff it is > 0.
    # Check it against the simulated robot: one short step of the law in free field.
    import math

    from auralservo.core.analysis import closed_loop_eigenvalues
    from auralservo.simulation.listeners import FreeFieldListener
    from auralservo.simulation.robot import Unicycle

    s = _servo_for("ild")
    robot, listener = Unicycle(s.mics), FreeFieldListener()
    source = np.array([0.0, 0.0, s.mics.height])
    checked = {True: 0, False: 0}
    for x_s, y_s in [(0.5, 1.0), (-1.0, 0.8), (3.5, 0.3), (-3.8, 0.2), (2.0, 0.5), (-0.3, 2.5)]:
        # Facing +y the robot's right is +x, so a source at (x_s, y_s) in F_m (x_M to the
        # right, y_M forward) lies at M + (x_s, y_s): M = (-x_s, -y_s), the axis behind M.
        pose = np.array([-x_s, -y_s - s.mics.offset, math.pi / 2])
        step = s.step(*listener.expected(robot.microphones_xyz(pose), source, 0.0))
        moved = robot.integrate(pose, step.command, 1e-3)
        after = s.step(*listener.expected(robot.microphones_xyz(moved), source, 0.0))
        shrinks = abs(after.error[0]) < abs(step.error[0])
        stable = float(np.min(closed_loop_eigenvalues(s, x_s, y_s).real)) > 0
        assert shrinks == stable, (x_s, y_s)
        checked[stable] += 1
    assert checked[True] and checked[False]  # both cases were seen


def test_the_combined_task_is_locally_stable_ahead_and_unstable_behind():
    from auralservo.core.analysis import stability_margin

    xs, ys = np.linspace(-3, 3, 25), np.linspace(0.2, 3, 12)
    import auralservo as asv

    for estimate in (None, asv.CircleEstimate()):
        s = _servo_for("ild+energy", estimate)
        assert np.nanmin(stability_margin(s, xs, ys)) > 0
        assert np.nanmax(stability_margin(s, xs, -ys)) < 0
