"""Interaction matrices (eqs. 16, 35), their kernels (23, 37, 39) and the robot Jacobian.

Everything here is checked against central finite differences of the free-field model:
a source at world (sx, sy), microphones where ``mic_positions`` puts them, E_i = K / l_i^2
(eqs. 7-8), rho = E_right / E_left (M1 is the right microphone) and, for L_E of eq. (35),
E = K / l^2 at the midpoint M (DESIGN.md, "Energy at M").
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from auralservo.core.geometry import MicPair, Pose, mic_midpoint, mic_positions, source_in_mic_frame
from auralservo.core.interaction import (
    apply_robot_jacobian,
    energy_row,
    exact_energy_interaction,
    exact_ild_interaction,
    ild_from_geometry,
    ild_row,
    robot_jacobian,
)

K = 3.7  # source power, arbitrary units
H = 1e-6  # finite-difference step (s)
FD_RTOL = 1e-6


# -- an independent free-field model ------------------------------------------------------
def _frame_axes(theta: float) -> tuple[np.ndarray, np.ndarray]:
    """World directions of x_M (towards the right microphone) and y_M (forward)."""
    forward = np.array([math.cos(theta), math.sin(theta)])
    right = np.array([math.sin(theta), -math.cos(theta)])
    return right, forward


def _rho_at_frame(m: np.ndarray, theta: float, source: np.ndarray, d: float) -> float:
    """rho = E_right / E_left for a microphone frame at M = m with heading theta."""
    right_dir, _ = _frame_axes(theta)
    right = m + 0.5 * d * right_dir
    left = m - 0.5 * d * right_dir
    e_right = K / np.sum((source - right) ** 2)
    e_left = K / np.sum((source - left) ** 2)
    return e_right / e_left


def _energy_at_frame(m: np.ndarray, source: np.ndarray) -> float:
    return K / np.sum((source - m) ** 2)


def _in_frame(m: np.ndarray, theta: float, source: np.ndarray) -> tuple[float, float]:
    right_dir, forward = _frame_axes(theta)
    rel = source - m
    return float(rel @ right_dir), float(rel @ forward)


def _moved_frame(m: np.ndarray, theta: float, v: np.ndarray, t: float) -> tuple[np.ndarray, float]:
    """Frame moved for time t at body velocity v = (v_x, v_y, omega_z) expressed in F_m.

    A straight path with a linear heading has the same first derivative at t = 0 as the
    exact screw motion, which is all that central differences at t = 0 see.
    """
    right_dir, forward = _frame_axes(theta)
    return m + t * (v[0] * right_dir + v[1] * forward), theta + t * v[2]


def _unicycle(pose: tuple[float, float, float], u: float, omega: float, t: float) -> Pose:
    """Exact unicycle motion about the wheel-axis centre R (REP-103) for time t."""
    x, y, th = pose
    if omega == 0.0:
        return Pose(x + u * t * math.cos(th), y + u * t * math.sin(th), th)
    r = u / omega
    th1 = th + omega * t
    return Pose(x + r * (math.sin(th1) - math.sin(th)), y - r * (math.cos(th1) - math.cos(th)), th1)


def _rho_robot(pose: Pose, source: np.ndarray, mics: MicPair) -> float:
    left, right = mic_positions(pose, mics)
    return (K / np.sum((source - right) ** 2)) / (K / np.sum((source - left) ** 2))


def _energy_robot(pose: Pose, source: np.ndarray, mics: MicPair) -> float:
    return K / np.sum((source - mic_midpoint(pose, mics)) ** 2)


def _central(f, h: float = H) -> float:
    return (f(h) - f(-h)) / (2.0 * h)


def _random_scene(rng: np.random.Generator, spacing: float, offset: float = 0.3):
    """A robot pose and a source at least 0.25 m from each microphone."""
    mics = MicPair(spacing=spacing, offset=offset)
    while True:
        pose = Pose(*rng.uniform(-3, 3, 2), rng.uniform(-math.pi, math.pi))
        source = rng.uniform(-4, 4, 2)
        left, right = mic_positions(pose, mics)
        if min(np.linalg.norm(source - left), np.linalg.norm(source - right)) > 0.25:
            return mics, pose, source


SEEDS = [0, 1, 2, 3, 4, 5, 6, 7]
UNIT_TWISTS = [np.array(v, dtype=float) for v in ((1, 0, 0), (0, 1, 0), (0, 0, 1))]


# -- the frame convention itself ------------------------------------------------------------
@pytest.mark.parametrize("seed", SEEDS)
def test_source_in_mic_frame_matches_hand_frame(seed):
    rng = np.random.default_rng(seed)
    mics, pose, source = _random_scene(rng, rng.uniform(0.1, 0.5), rng.uniform(-0.5, 0.5))
    m = mic_midpoint(pose, mics)
    expected = _in_frame(m, pose.theta, source)
    assert np.allclose(source_in_mic_frame(pose, source, mics), expected, atol=1e-12)
    # M1 (x_M > 0) is the right microphone and lies at x_M = +d/2 on the baseline.
    left, right = mic_positions(pose, mics)
    assert np.allclose(_in_frame(m, pose.theta, right), (0.5 * mics.spacing, 0.0), atol=1e-12)
    assert np.allclose(_in_frame(m, pose.theta, left), (-0.5 * mics.spacing, 0.0), atol=1e-12)
    # and the geometric rho of eqs. (10), (12) is E_right / E_left of the free-field model.
    x_s, y_s = expected
    assert ild_from_geometry(x_s, y_s, mics.spacing) == pytest.approx(
        _rho_robot(pose, source, mics), rel=1e-12
    )


# -- L_rho, eq. (16) ----------------------------------------------------------------------
@pytest.mark.parametrize("seed", SEEDS)
def test_ild_interaction_matches_finite_differences_of_frame_motion(seed):
    rng = np.random.default_rng(100 + seed)
    d = rng.uniform(0.1, 0.6)
    mics, pose, source = _random_scene(rng, d)
    m = mic_midpoint(pose, mics)
    x_s, y_s = _in_frame(m, pose.theta, source)
    L = exact_ild_interaction(x_s, y_s, d)
    assert L.shape == (1, 3)
    twists = [*UNIT_TWISTS, rng.normal(size=3)]
    for v in twists:

        def rho_t(t, v=v):
            return _rho_at_frame(*_moved_frame(m, pose.theta, v, t), source, d)

        fd = _central(rho_t)
        assert float(L[0] @ v) == pytest.approx(fd, rel=FD_RTOL, abs=1e-8 * (1 + abs(fd)))


@settings(max_examples=60, deadline=None, derandomize=True)
@given(
    x_s=st.floats(-5, 5),
    y_s=st.floats(-5, 5),
    d=st.floats(0.05, 1.0),
    v=st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1)),
)
def test_ild_row_matches_finite_differences_hypothesis(x_s, y_s, d, v):
    assume(min(math.hypot(x_s - d / 2, y_s), math.hypot(x_s + d / 2, y_s)) > 0.2)
    m, theta = np.zeros(2), 0.3
    right_dir, forward = _frame_axes(theta)
    source = x_s * right_dir + y_s * forward
    v = np.array(v)
    rho = ild_from_geometry(x_s, y_s, d)
    fd = _central(lambda t: _rho_at_frame(*_moved_frame(m, theta, v, t), source, d))
    row = np.array(ild_row(rho, x_s, y_s, d))
    scale = abs(rho) * (1 + float(np.abs(v).sum()))
    assert float(row @ v) == pytest.approx(fd, rel=1e-5, abs=1e-7 * scale)


def test_ild_row_denominator_is_squared_distance_to_m1():
    # l^2 + d^2/4 - d x = l1^2 (eq. 12); the row is (15) divided by it.
    rng = np.random.default_rng(7)
    for _ in range(20):
        x, y, d, rho = rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(0.1, 0.5), 2.0
        l1_sq = (x - d / 2) ** 2 + y**2
        expected = np.array(
            [2 * x * (rho - 1) - d * (rho + 1), 2 * y * (rho - 1), y * d * (rho + 1)]
        )
        assert np.allclose(ild_row(rho, x, y, d), expected / l1_sq, rtol=1e-12)


# -- L_E, eq. (35) -------------------------------------------------------------------------
@pytest.mark.parametrize("seed", SEEDS)
def test_energy_interaction_matches_finite_differences_at_midpoint(seed):
    rng = np.random.default_rng(200 + seed)
    mics, pose, source = _random_scene(rng, rng.uniform(0.1, 0.6))
    m = mic_midpoint(pose, mics)
    x_s, y_s = _in_frame(m, pose.theta, source)
    energy = _energy_at_frame(m, source)
    L = exact_energy_interaction(x_s, y_s, energy)
    assert L.shape == (1, 3)
    assert L[0, 2] == 0.0
    for v in [*UNIT_TWISTS, rng.normal(size=3)]:
        fd = _central(lambda t, v=v: _energy_at_frame(_moved_frame(m, pose.theta, v, t)[0], source))
        assert float(L[0] @ v) == pytest.approx(fd, rel=FD_RTOL, abs=1e-9 * energy)


@settings(max_examples=50, deadline=None, derandomize=True)
@given(x_s=st.floats(-5, 5), y_s=st.floats(-5, 5), scale=st.floats(1e-3, 1e3))
def test_energy_row_is_linear_in_energy_and_matches_eq35(x_s, y_s, scale):
    assume(math.hypot(x_s, y_s) > 0.1)
    energy = K / (x_s**2 + y_s**2)
    row = np.array(energy_row(energy, x_s, y_s))
    l_sq = x_s**2 + y_s**2
    # -2 E / l * L_l with L_l = [-x/l, -y/l, 0], eq. (33)-(35).
    L_l = np.array([-x_s, -y_s, 0.0]) / math.sqrt(l_sq)
    tol = 1e-12 * np.abs(row).max()
    assert np.allclose(row, -2 * energy / math.sqrt(l_sq) * L_l, rtol=1e-12, atol=tol)
    assert np.allclose(
        energy_row(scale * energy, x_s, y_s), scale * row, rtol=1e-12, atol=scale * tol
    )


# -- J_r, eq. (5) in REP-103 -----------------------------------------------------------------
def _midpoint_twist_in_frame(pose0: Pose, mics: MicPair, u: float, omega: float) -> np.ndarray:
    """Finite-difference velocity (v_x, v_y, omega_z) of M in F_m under unicycle (u, omega)."""
    p = (pose0.x, pose0.y, pose0.theta)
    vel = _central(lambda t: mic_midpoint(_unicycle(p, u, omega, t), mics))
    omega_z = _central(lambda t: _unicycle(p, u, omega, t).theta)
    right_dir, forward = _frame_axes(pose0.theta)
    return np.array([vel @ right_dir, vel @ forward, omega_z])


@pytest.mark.parametrize("seed", SEEDS)
def test_robot_jacobian_columns_match_unicycle_finite_differences(seed):
    rng = np.random.default_rng(300 + seed)
    offset = [0.3, -0.4, 0.0, 0.9, -0.05, 0.2, 0.6, -1.0][seed]
    mics = MicPair(spacing=0.31, offset=offset)
    pose = Pose(*rng.uniform(-3, 3, 2), rng.uniform(-math.pi, math.pi))
    Jr = robot_jacobian(mics)
    assert Jr.shape == (3, 2)
    col_u = _midpoint_twist_in_frame(pose, mics, 1.0, 0.0)
    col_w = _midpoint_twist_in_frame(pose, mics, 0.0, 1.0)
    assert np.allclose(col_u, Jr[:, 0], atol=1e-8)
    assert np.allclose(col_w, Jr[:, 1], atol=1e-8)
    assert np.allclose(col_w, [-offset, 0.0, 1.0], atol=1e-8)
    u, omega = rng.uniform(-1, 1, 2)
    assert np.allclose(_midpoint_twist_in_frame(pose, mics, u, omega), Jr @ [u, omega], atol=1e-8)


def test_paper_eq5_plus_dx_does_not_match_mics_ahead_of_axis():
    # Eq. (5) has +D_x: it would hold for M lying D_x *behind* R. With the microphones ahead
    # (D_x > 0, REP-103), M moves to the left (v_x < 0 along x_M) when the robot turns CCW.
    rng = np.random.default_rng(11)
    for offset in (0.3, 0.1, 0.75):
        mics = MicPair(offset=offset)
        pose = Pose(*rng.uniform(-2, 2, 2), rng.uniform(-math.pi, math.pi))
        paper_jr = np.array([[0.0, offset], [1.0, 0.0], [0.0, 1.0]])
        fd = _midpoint_twist_in_frame(pose, mics, 0.0, 1.0)
        assert fd[0] == pytest.approx(-offset, abs=1e-8)
        assert not np.allclose(fd, paper_jr[:, 1], atol=1e-3)
        assert not np.allclose(robot_jacobian(mics), paper_jr)
        # The paper's sign is right only for a midpoint behind the axis.
        behind = MicPair(offset=-offset)
        assert np.allclose(
            _midpoint_twist_in_frame(pose, behind, 0.0, 1.0), paper_jr[:, 1], atol=1e-8
        )


@settings(max_examples=50, deadline=None, derandomize=True)
@given(
    row=st.tuples(*[st.floats(-1e3, 1e3)] * 3),
    offset=st.floats(-2, 2),
)
def test_apply_robot_jacobian_equals_row_times_jr(row, offset):
    expected = np.array(row) @ robot_jacobian(MicPair(offset=offset))
    assert np.allclose(apply_robot_jacobian(row, offset), expected, rtol=1e-12, atol=1e-9)


# -- J = L J_r (eqs. 4, 41): robot motion ---------------------------------------------------------
@pytest.mark.parametrize("seed", SEEDS)
def test_full_jacobian_matches_finite_differences_of_robot_motion(seed):
    rng = np.random.default_rng(400 + seed)
    mics, pose, source = _random_scene(rng, rng.uniform(0.1, 0.5), rng.uniform(-0.6, 0.6))
    x_s, y_s = source_in_mic_frame(pose, source, mics)
    energy = _energy_robot(pose, source, mics)
    Jr = robot_jacobian(mics)
    J_rho = exact_ild_interaction(x_s, y_s, mics.spacing) @ Jr
    J_e = exact_energy_interaction(x_s, y_s, energy) @ Jr
    p = (pose.x, pose.y, pose.theta)
    for u, omega in ((1.0, 0.0), (0.0, 1.0), tuple(rng.uniform(-1, 1, 2))):
        fd_rho = _central(lambda t, u=u, w=omega: _rho_robot(_unicycle(p, u, w, t), source, mics))
        fd_e = _central(lambda t, u=u, w=omega: _energy_robot(_unicycle(p, u, w, t), source, mics))
        assert float(J_rho[0] @ [u, omega]) == pytest.approx(fd_rho, rel=FD_RTOL, abs=1e-8)
        assert float(J_e[0] @ [u, omega]) == pytest.approx(fd_e, rel=FD_RTOL, abs=1e-9 * energy)
    # The row-wise helper used by the servo agrees with the matrix product.
    rho = ild_from_geometry(x_s, y_s, mics.spacing)
    assert np.allclose(
        apply_robot_jacobian(ild_row(rho, x_s, y_s, mics.spacing), mics.offset), J_rho[0]
    )


@settings(max_examples=40, deadline=None, derandomize=True)
@given(
    offset=st.floats(0.05, 1.0),
    sx=st.floats(-4, 4),
    sy=st.floats(-4, 4),
    theta=st.floats(-math.pi, math.pi),
)
def test_paper_jr_sign_mismatches_finite_differences_for_mics_ahead(offset, sx, sy, theta):
    # d rho / d omega under a CCW turn: the REP-103 J_r matches, the paper's +D_x does not,
    # unless the ILD row's x component happens to vanish (then the sign does not matter).
    mics = MicPair(offset=offset)
    pose = Pose(0.0, 0.0, theta)
    source = np.array([sx, sy])
    left, right = mic_positions(pose, mics)
    assume(min(np.linalg.norm(source - left), np.linalg.norm(source - right)) > 0.3)
    x_s, y_s = source_in_mic_frame(pose, source, mics)
    L = exact_ild_interaction(x_s, y_s, mics.spacing)[0]
    assume(abs(L[0]) * offset > 1e-3 * (abs(L[2]) + abs(L[0]) + 1e-12))
    fd = _central(lambda t: _rho_robot(_unicycle((0.0, 0.0, theta), 0.0, 1.0, t), source, mics))
    ours = L @ robot_jacobian(mics)[:, 1]
    paper = L @ np.array([offset, 0.0, 1.0])
    tol = 1e-6 * (abs(fd) + abs(L).sum())
    assert ours == pytest.approx(fd, abs=tol)
    assert abs(paper - fd) > 100 * tol


# -- kernels, eqs. (23), (37), (39) -------------------------------------------------------------
def _kernel_points(seed: int, n: int = 25):
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        d = rng.uniform(0.1, 0.6)
        x, y = rng.uniform(-4, 4, 2)
        if min(math.hypot(x - d / 2, y), math.hypot(x + d / 2, y)) > 0.2:
            out.append((x, y, d))
    return out


def test_eq23_columns_span_kernel_of_ild_interaction():
    for x, y, d in _kernel_points(500):
        rho = ild_from_geometry(x, y, d)
        L = exact_ild_interaction(x, y, d)
        S = np.array(
            [
                [y * d * (1 + rho), 2 * y * (rho - 1)],
                [0.0, d * (rho + 1) + 2 * x * (1 - rho)],
                [d * (rho + 1) + 2 * x * (1 - rho), 0.0],
            ]
        )
        scale = np.abs(L).max() * np.abs(S).max()
        assert np.allclose(L @ S, 0.0, atol=1e-12 * scale)
        # Rank 2 and the same span as scipy's null space of L.
        N = scipy.linalg.null_space(L)
        assert N.shape == (3, 2)
        assert np.linalg.matrix_rank(S) == 2
        assert np.linalg.matrix_rank(np.hstack([N, S / np.abs(S).max()]), tol=1e-8) == 2


def test_eq37_columns_span_kernel_of_energy_interaction():
    for x, y, _d in _kernel_points(501):
        energy = K / (x * x + y * y)
        L = exact_energy_interaction(x, y, energy)
        S = np.array([[0.0, -y], [0.0, x], [1.0, 0.0]])
        assert np.allclose(L @ S, 0.0, atol=1e-12 * np.abs(L).max() * (1 + np.abs(S).max()))
        N = scipy.linalg.null_space(L)
        assert N.shape == (3, 2)
        assert np.linalg.matrix_rank(np.hstack([N, S / np.abs(S).max()]), tol=1e-8) == 2


def test_eq39_is_the_one_dimensional_kernel_of_the_stacked_interaction():
    for x, y, d in _kernel_points(502):
        L = np.vstack(
            [exact_ild_interaction(x, y, d), exact_energy_interaction(x, y, K / (x * x + y * y))]
        )
        s = np.array([y, -x, 1.0])
        assert np.allclose(L @ s, 0.0, atol=1e-12 * np.abs(L).max() * np.abs(s).max())
        N = scipy.linalg.null_space(L)
        assert N.shape == (3, 1)
        cos = abs(float(N[:, 0] @ s)) / np.linalg.norm(s)
        assert cos == pytest.approx(1.0, abs=1e-9)


@pytest.mark.parametrize("seed", SEEDS[:4])
def test_kernel_motions_leave_features_constant_to_first_order(seed):
    # Moving the frame along (39) keeps rho and E fixed: a circle about the source, facing it.
    rng = np.random.default_rng(600 + seed)
    mics, pose, source = _random_scene(rng, 0.31)
    m = mic_midpoint(pose, mics)
    x, y = _in_frame(m, pose.theta, source)
    v = np.array([y, -x, 1.0])
    d_rho = _central(lambda t: _rho_at_frame(*_moved_frame(m, pose.theta, v, t), source, 0.31))
    d_e = _central(lambda t: _energy_at_frame(_moved_frame(m, pose.theta, v, t)[0], source))
    # Compare with a generic motion of the same size, which does change them.
    w = np.array([1.0, 1.0, 1.0]) * np.linalg.norm(v) / math.sqrt(3)
    g_rho = _central(lambda t: _rho_at_frame(*_moved_frame(m, pose.theta, w, t), source, 0.31))
    assert abs(d_rho) < 1e-6 * (1 + abs(g_rho))
    assert abs(d_e) < 1e-6 * _energy_at_frame(m, source)
