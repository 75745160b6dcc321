"""An independent oracle of the control law, eqs. (40)-(41), written from the paper with numpy.

The oracle never imports the library's rows, estimates, gains or solvers: it builds
L-hat from (17) and (36) with the fixed strategy of Fig. 6, J = L-hat J_r with the REP-103
J_r = [[0, -D_x], [1, 0], [0, 1]] (DESIGN.md section 2), the normalised energy feature
e_E = E_M / E* - 1, q = -lambda(||e||_inf) J^-1 e, and a saturation that keeps the direction.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import auralservo as asv
from auralservo.core.law import saturate
from auralservo.core.servo import VANISHING_GAIN_RATIO

D = 0.31
DX = 0.30


# -- the oracle -------------------------------------------------------------------------
def oracle_gain(x: float, l0: float = 0.45, linf: float = 0.0, slope: float = 0.675) -> float:
    return (l0 - linf) * math.exp(-slope * x / (l0 - linf)) + linf


def oracle_estimate(rho: float, depth: float = 1.0, lateral: float = 1.0):
    return float(np.sign(rho - 1.0)) * lateral, depth


def oracle_L(rho, e_norm, x_hat, y_hat, d):
    """Rows (17) and (36) (the latter for the normalised feature E_M / E*)."""
    l_sq = x_hat**2 + y_hat**2
    den = l_sq + d**2 / 4 - d * x_hat
    l_rho = (
        np.array(
            [2 * x_hat * (rho - 1) - d * (rho + 1), 2 * y_hat * (rho - 1), y_hat * d * (rho + 1)]
        )
        / den
    )
    l_e = e_norm * np.array([2 * x_hat / l_sq, 2 * y_hat / l_sq, 0.0])
    return l_rho, l_e


def oracle_jr(dx):
    return np.array([[0.0, -dx], [1.0, 0.0], [0.0, 1.0]])


def oracle_saturate(q, lin=0.5, ang=1.0):
    s = max(abs(q[0]) / lin, abs(q[1]) / ang)
    return q / s if s > 1 else q


def oracle_command(
    e_left,
    e_right,
    e_star,
    task="ild+energy",
    rho_star=1.0,
    d=D,
    dx=DX,
    depth=1.0,
    lateral=1.0,
    gain=oracle_gain,
    lin=0.5,
    ang=1.0,
):
    rho = e_right / e_left
    e_norm = 0.5 * (e_left + e_right) / e_star if e_star else None
    x_hat, y_hat = oracle_estimate(rho, depth, lateral)
    l_rho, l_e = oracle_L(rho, e_norm if e_norm is not None else 1.0, x_hat, y_hat, d)
    Jr = oracle_jr(dx)
    if task == "ild+energy":
        J = np.vstack([l_rho, l_e]) @ Jr
        e = np.array([rho - rho_star, e_norm - 1.0])
        q = -gain(np.abs(e).max()) * np.linalg.inv(J) @ e
    elif task == "ild":
        j = l_rho @ Jr[:, 1]
        e = rho - rho_star
        q = np.array([0.0, -gain(abs(e)) * e / j])
    elif task == "ild-pinv":
        J = (l_rho @ Jr)[None, :]
        e = np.array([rho - rho_star])
        q = -gain(abs(e[0])) * np.linalg.pinv(J) @ e
    elif task == "energy":
        j = l_e @ Jr[:, 0]
        e = e_norm - 1.0
        q = np.array([-gain(abs(e)) * e / j, 0.0])
    elif task == "energy-pinv":
        J = (l_e @ Jr)[None, :]
        e = np.array([e_norm - 1.0])
        q = -gain(abs(e[0])) * np.linalg.pinv(J) @ e
    else:  # pragma: no cover - test bug
        raise AssertionError(task)
    return oracle_saturate(np.asarray(q, dtype=float), lin, ang)


def _servo(task="ild+energy", e_star=1.0, dx=DX, **kw):
    servo = asv.Servo(asv.MicPair(spacing=D, offset=dx), task=task, **kw)
    servo.set_desired(rho=1.0, energy=e_star if "energy" in task else None)
    return servo


def _random_energies(rng, n, spread=1.5):
    """Log-uniform energies around E* = 1 (a factor 10**spread either way), per channel."""
    return 10.0 ** rng.uniform(-spread, spread, size=(n, 2))


TASK_NAMES = ["ild+energy", "ild", "ild-pinv", "energy", "energy-pinv"]


# -- agreement over many energies ------------------------------------------------------------
@pytest.mark.parametrize("task", TASK_NAMES)
def test_servo_matches_oracle_over_random_energies(task):
    rng = np.random.default_rng(TASK_NAMES.index(task))
    e_star = 1.0
    servo = _servo(task, e_star)
    for e_left, e_right in _random_energies(rng, 400):
        expected = oracle_command(e_left, e_right, e_star, task=task)
        cmd = servo.command(left=e_left, right=e_right)
        assert isinstance(cmd, asv.Command)
        assert np.allclose(cmd, expected, rtol=1e-9, atol=1e-12), (task, e_left, e_right)


@settings(max_examples=150, deadline=None, derandomize=True)
@given(
    task=st.sampled_from(TASK_NAMES),
    log_left=st.floats(-4, 4),
    log_right=st.floats(-4, 4),
    log_star=st.floats(-6, 6),
    dx=st.floats(-0.6, 0.6),
)
def test_servo_matches_oracle_hypothesis(task, log_left, log_right, log_star, dx):
    # Energies in arbitrary units: the normalised feature makes the command scale-free.
    e_star = 10.0**log_star
    e_left, e_right = e_star * 10.0**log_left, e_star * 10.0**log_right
    expected = oracle_command(e_left, e_right, e_star, task=task, dx=dx)
    servo = _servo(task, e_star, dx=dx)
    step = servo.step(left=e_left, right=e_right)
    # |D_x| < 1 = y-hat: det of eq. (42) (with -D_x) stays away from zero.
    assert step.status in (
        asv.ServoStatus.OK, asv.ServoStatus.SATURATED, asv.ServoStatus.GAIN_VANISHED
    )
    # A vanishing gain has its own status, exactly when lambda < 1e-3 lambda(0).
    vanished = step.gain < VANISHING_GAIN_RATIO * 0.45
    assert (step.status is asv.ServoStatus.GAIN_VANISHED) == vanished
    assert np.allclose(step.command, expected, rtol=1e-8, atol=1e-12)


def test_energy_scale_does_not_change_the_command():
    rng = np.random.default_rng(42)
    for e_left, e_right in _random_energies(rng, 50):
        ref = _servo(e_star=1.0).command(left=e_left, right=e_right)
        for k in (1e-9, 1e-3, 1e4, 1e12):
            cmd = _servo(e_star=k).command(left=k * e_left, right=k * e_right)
            assert np.allclose(cmd, ref, rtol=1e-9, atol=1e-14)


@pytest.mark.parametrize("mode", ["desired", "mean"])
def test_interaction_at_desired_and_mean_match_oracle(mode):
    rng = np.random.default_rng(5)
    servo = _servo(interaction=mode)
    Jr = oracle_jr(DX)
    # At the desired features rho* = 1 gives x-hat = 0 and E_M / E* = 1.
    l_rho_d, l_e_d = oracle_L(1.0, 1.0, 0.0, 1.0, D)
    J_des = np.vstack([l_rho_d, l_e_d]) @ Jr
    for e_left, e_right in _random_energies(rng, 200, spread=1.0):
        rho = e_right / e_left
        e_norm = 0.5 * (e_left + e_right)
        x_hat, y_hat = oracle_estimate(rho)
        l_rho, l_e = oracle_L(rho, e_norm, x_hat, y_hat, D)
        J_now = np.vstack([l_rho, l_e]) @ Jr
        J = J_des if mode == "desired" else 0.5 * (J_des + J_now)
        e = np.array([rho - 1.0, e_norm - 1.0])
        q = oracle_saturate(-oracle_gain(np.abs(e).max()) * np.linalg.solve(J, e))
        step = servo.step(left=e_left, right=e_right)
        assert np.allclose(step.jacobian, J, rtol=1e-12, atol=1e-14)
        assert np.allclose(step.command, q, rtol=1e-9, atol=1e-12)


# -- determinant, eq. (42) with D_x -> -D_x -------------------------------------------------------
@pytest.mark.parametrize("dx", [0.3, 0.0, -0.2, 0.8, -0.7])
def test_determinant_matches_eq42_with_dx_sign_flipped(dx):
    rng = np.random.default_rng(9)
    servo = _servo(dx=dx)
    for e_left, e_right in _random_energies(rng, 100):
        step = servo.step(left=e_left, right=e_right)
        rho = e_right / e_left
        e_norm = 0.5 * (e_left + e_right)
        x_hat, y_hat = oracle_estimate(rho)  # |x-hat| = y-hat = 1 (x-hat = 0 only at rho = 1)
        l_sq = x_hat**2 + y_hat**2
        den = l_sq + D**2 / 4 - D * x_hat
        closed = 2 * e_norm * y_hat * D * (-dx - y_hat) * (1 + rho) / (l_sq * den)
        assert step.determinant == pytest.approx(closed, rel=1e-9)
        assert step.determinant == pytest.approx(np.linalg.det(np.array(step.jacobian)), rel=1e-9)
        # The paper's (42) with +D_x is a different number whenever D_x != 0.
        paper = 2 * e_norm * y_hat * D * (dx - y_hat) * (1 + rho) / (l_sq * den)
        if dx != 0:
            assert step.determinant != pytest.approx(paper, rel=1e-3)


def test_determinant_never_vanishes_for_mics_ahead_of_axis():
    # det is proportional to (-D_x - y-hat) < 0 for D_x >= 0 and y-hat > 0.
    rng = np.random.default_rng(10)
    for dx in (0.0, 0.3, 1.0):
        for depth in (0.1, 0.3, 1.0, 3.0):
            servo = _servo(dx=dx, estimate=asv.FixedEstimate(depth=depth))
            for e_left, e_right in _random_energies(rng, 30, spread=3):
                step = servo.step(left=e_left, right=e_right)
                assert step.determinant < 0
                assert step.status is not asv.ServoStatus.SINGULAR


# -- rho = 1 and the sign of omega ---------------------------------------------------------------
@pytest.mark.parametrize("task", TASK_NAMES)
def test_rho_exactly_one_gives_x_hat_zero_and_finite_command(task):
    servo = _servo(task, e_star=2.0)
    for energy in (0.5, 2.0, 7.0):
        step = servo.step(left=energy, right=energy)
        assert step.estimate == (0.0, 1.0)
        assert step.estimate.x == 0.0
        assert all(math.isfinite(v) for v in step.command)
        assert np.allclose(step.command, oracle_command(energy, energy, 2.0, task=task))
    # With rho = rho* the ILD error is zero, and at E* the whole command vanishes.
    assert servo.command(left=2.0, right=2.0) == (0.0, 0.0)


@pytest.mark.parametrize("task", ["ild+energy", "ild", "ild-pinv"])
def test_louder_side_sets_the_sign_of_omega_rep103(task):
    # Left louder: the source is on the left, turn counter-clockwise (omega > 0).
    # At E_M = E* (combined task) and for ILDs of up to 6 dB (scalar J of the ILD task keeps
    # its sign there with the Fig. 6 settings).
    rng = np.random.default_rng(12)
    for ratio in 10.0 ** rng.uniform(0.01, 0.6, size=100):
        for louder, sign in (("left", 1.0), ("right", -1.0)):
            e_loud, e_quiet = 2 * ratio / (1 + ratio), 2 / (1 + ratio)  # mean energy 1 = E*
            if louder == "left":
                cmd = _servo(task).command(left=e_loud, right=e_quiet)
            else:
                cmd = _servo(task).command(left=e_quiet, right=e_loud)
            assert math.copysign(1.0, cmd.omega) == sign and cmd.omega != 0.0, (task, ratio)


def test_combined_task_omega_sign_holds_for_any_ild_at_desired_energy():
    # Up to ILDs of ~25 dB; beyond ~500 the paper's gain exp(-1.5 ||e||) underflows to 0.
    for ratio in np.geomspace(1.001, 300.0, 60):
        e_loud, e_quiet = 2 * ratio / (1 + ratio), 2 / (1 + ratio)
        assert _servo().command(left=e_loud, right=e_quiet).omega > 0
        assert _servo().command(left=e_quiet, right=e_loud).omega < 0


def test_too_quiet_drives_forward_too_loud_drives_back():
    servo = _servo()
    assert servo.command(left=0.2, right=0.2).u > 0
    assert servo.command(left=5.0, right=5.0).u < 0
    energy = _servo("energy")
    assert energy.command(left=0.2, right=0.2).u > 0
    assert energy.command(left=5.0, right=5.0).u < 0


# -- gains -----------------------------------------------------------------------------------------
def test_paper_gain_values():
    g = asv.paper_gain()
    assert g(0.0) == pytest.approx(0.45, rel=1e-15)
    assert g(1.0) == pytest.approx(0.45 * math.exp(-1.5), rel=1e-14)
    assert g(2.0) == pytest.approx(0.45 * math.exp(-3.0), rel=1e-14)
    assert g(0.1) == pytest.approx(0.45 * math.exp(-0.15), rel=1e-14)
    assert g(1e6) == pytest.approx(0.0, abs=1e-300)
    # slope at zero is -l0' = -0.675 = -0.45 * 1.5
    h = 1e-7
    assert (g(h) - g(-h)) / (2 * h) == pytest.approx(-0.675, rel=1e-6)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(
    l0=st.floats(0.01, 10),
    frac=st.floats(0.0, 0.99),
    slope=st.floats(0.01, 50),
    x=st.floats(0, 100),
)
def test_adaptive_gain_is_vispss_formula(l0, frac, slope, x):
    linf = frac * l0
    g = asv.AdaptiveGain(at_zero=l0, at_infinity=linf, slope_at_zero=slope)
    assert g(x) == pytest.approx(oracle_gain(x, l0, linf, slope), rel=1e-12, abs=1e-300)
    assert g(0.0) == pytest.approx(l0, rel=1e-14)
    assert linf - 1e-12 <= g(x) <= l0 + 1e-12


def test_adaptive_gain_rejects_bad_parameters():
    with pytest.raises(ValueError):
        asv.AdaptiveGain(at_zero=0.1, at_infinity=0.2)
    with pytest.raises(ValueError):
        asv.AdaptiveGain(at_zero=-1.0)
    with pytest.raises(ValueError):
        asv.ConstantGain(0.0)
    with pytest.raises(ValueError):
        asv.ConstantGain(float("nan"))


def test_servo_uses_gain_of_infinity_norm_of_error():
    servo = _servo(e_star=1.0)
    step = servo.step(left=0.4, right=1.0)
    e = np.array([1.0 / 0.4 - 1.0, 0.7 - 1.0])
    assert step.error == pytest.approx(tuple(e), rel=1e-12)
    assert step.gain == pytest.approx(0.45 * math.exp(-1.5 * np.abs(e).max()), rel=1e-12)


@pytest.mark.parametrize("task", TASK_NAMES)
def test_constant_gain_matches_oracle(task):
    rng = np.random.default_rng(13 + TASK_NAMES.index(task))
    servo = _servo(task, gain=asv.ConstantGain(0.3))
    for e_left, e_right in _random_energies(rng, 100):
        expected = oracle_command(e_left, e_right, 1.0, task=task, gain=lambda x: 0.3)
        assert np.allclose(servo.command(left=e_left, right=e_right), expected, rtol=1e-9)
    assert servo.step(left=0.3, right=2.0).gain == 0.3


# -- saturation ------------------------------------------------------------------------------------
@settings(max_examples=100, deadline=None, derandomize=True)
@given(
    u=st.floats(-1e6, 1e6),
    omega=st.floats(-1e6, 1e6),
    lin=st.floats(0.01, 5),
    ang=st.floats(0.01, 5),
)
def test_saturate_keeps_direction_and_respects_limits(u, omega, lin, ang):
    cmd, saturated = saturate(u, omega, asv.VelocityLimits(lin, ang))
    assert abs(cmd.u) <= lin * (1 + 1e-12) and abs(cmd.omega) <= ang * (1 + 1e-12)
    # Same direction: parallel and not reversed.
    assert cmd.u * omega == pytest.approx(cmd.omega * u, rel=1e-9, abs=1e-12 * (1 + abs(u)))
    assert cmd.u * u >= 0 and cmd.omega * omega >= 0
    inside = abs(u) <= lin and abs(omega) <= ang
    assert saturated is (not inside)
    if inside:
        assert cmd == (u, omega)
    else:
        assert max(abs(cmd.u) / lin, abs(cmd.omega) / ang) == pytest.approx(1.0, rel=1e-12)


def test_servo_saturation_matches_oracle_and_reports_it():
    rng = np.random.default_rng(14)
    lin, ang = 0.05, 0.1
    servo = _servo(limits=asv.VelocityLimits(lin, ang))
    n_saturated = 0
    for e_left, e_right in _random_energies(rng, 200):
        step = servo.step(left=e_left, right=e_right)
        raw = oracle_command(e_left, e_right, 1.0, lin=1e300, ang=1e300)
        expected = oracle_saturate(raw, lin, ang)
        assert np.allclose(step.command, expected, rtol=1e-9, atol=1e-15)
        assert abs(step.command.u) <= lin * (1 + 1e-12)
        assert abs(step.command.omega) <= ang * (1 + 1e-12)
        if max(abs(raw[0]) / lin, abs(raw[1]) / ang) > 1:
            n_saturated += 1
            assert step.status is asv.ServoStatus.SATURATED
            # Direction preserved.
            assert step.command.u * raw[1] == pytest.approx(step.command.omega * raw[0], abs=1e-12)
        elif step.gain < VANISHING_GAIN_RATIO * 0.45:
            assert step.status is asv.ServoStatus.GAIN_VANISHED
        else:
            assert step.status is asv.ServoStatus.OK
    assert n_saturated > 50


# -- singular J ------------------------------------------------------------------------------------
def test_singular_jacobian_gives_finite_command_and_singular_status():
    # det is proportional to (-D_x - y-hat): D_x = -1 (M 1 m behind the axis) and y-hat = 1
    # make J exactly singular for every rho.
    servo = asv.Servo(asv.MicPair(offset=-1.0), estimate=asv.FixedEstimate(depth=1.0))
    servo.set_desired(rho=1.0, energy=1.0)
    rng = np.random.default_rng(15)
    for e_left, e_right in [*_random_energies(rng, 50), (1.0, 1.0 + 1e-9), (0.3, 0.3)]:
        step = servo.step(left=e_left, right=e_right)
        rho = e_right / e_left
        closed = 2 * 0.5 * (e_left + e_right) * 1.0 * D * (1.0 - 1.0) * (1 + rho)
        assert closed == 0.0
        assert abs(step.determinant) < 1e-9 * np.sum(np.square(step.jacobian))
        assert step.status is asv.ServoStatus.SINGULAR
        assert all(math.isfinite(v) for v in step.command)
        assert abs(step.command.u) <= 0.5 and abs(step.command.omega) <= 1.0


def test_near_singular_jacobian_is_damped():
    # Slightly off the singular offset: still finite, still within limits.
    for offset in (-1.0 + 1e-12, -1.0 - 1e-12, -1.0):
        servo = asv.Servo(asv.MicPair(offset=offset))
        servo.set_desired(energy=1.0)
        step = servo.step(left=0.5, right=0.9)
        assert step.status is asv.ServoStatus.SINGULAR
        assert all(math.isfinite(v) for v in step.command)


# -- teach -----------------------------------------------------------------------------------------
@pytest.mark.parametrize("task", TASK_NAMES)
def test_teach_then_command_at_teach_energies_is_zero(task):
    rng = np.random.default_rng(16)
    for log_left, log_ratio in zip(rng.uniform(-8, 8, 20), rng.uniform(-5, 5, 20)):
        e_left, e_right = 10.0**log_left, 10.0 ** (log_left + log_ratio)
        servo = asv.Servo(asv.MicPair(), task=task)
        servo.teach(left=e_left, right=e_right)
        assert servo.desired["energy"] == pytest.approx(0.5 * (e_left + e_right), rel=1e-15)
        assert servo.desired["rho"] == pytest.approx(e_right / e_left, rel=1e-15)
        step = servo.step(left=e_left, right=e_right)
        assert np.allclose(step.error, 0.0, atol=1e-15)
        assert np.allclose(step.command, (0.0, 0.0), atol=1e-15)


def test_teach_with_paper_rho_star_one_still_turns():
    servo = _servo()
    servo.teach(left=1.0, right=2.0, rho=1.0)
    assert servo.desired == {"rho": 1.0, "energy": 1.5}
    cmd = servo.command(left=1.0, right=2.0)
    assert cmd.omega < 0  # right louder: turn clockwise
    assert np.allclose(cmd, oracle_command(1.0, 2.0, 1.5))


# -- documented behaviours of the paper's law at large errors ------------------------------------
def test_paper_gain_vanishes_for_huge_errors_so_the_robot_stops():
    # lambda(x) = 0.45 exp(-1.5 x) with linf = 0: an ILD error of 1000 gives no motion at all.
    cmd = _servo().command(left=1e-3, right=1.0)
    assert cmd == (0.0, 0.0) or max(abs(cmd.u), abs(cmd.omega)) < 1e-300


def test_ild_rotation_only_jacobian_changes_sign_beyond_about_7db_with_fig6_settings():
    # Scalar J = L_rho J_r[:, 1] = [(y-hat + D_x) d (rho + 1) - 2 D_x |rho - 1|] / den with the
    # fixed estimate: it vanishes at rho_c = ((1 + D_x) d + 2 D_x) / (2 D_x - (1 + D_x) d).
    rho_c = ((1 + DX) * D + 2 * DX) / (2 * DX - (1 + DX) * D)
    assert rho_c == pytest.approx(5.09, abs=0.01)
    servo = _servo("ild")
    below = servo.step(left=1.0, right=0.99 * rho_c)
    above = servo.step(left=1.0, right=1.01 * rho_c)
    assert below.jacobian[0][0] > 0 > above.jacobian[0][0]
    assert below.command.omega < 0 < above.command.omega
    # Symmetric on the left: rho < 1 / rho_c.
    assert servo.command(left=1.01 * rho_c, right=1.0).omega < 0
