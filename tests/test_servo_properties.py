"""Property tests of the servo: any input gives a finite, bounded command or a clear error."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import auralservo as asv
from auralservo.core.features import EnergyInputError

TASK_NAMES = sorted(asv.TASKS)
ESTIMATES = [asv.FixedEstimate(), asv.CircleEstimate()]
MODES = ["current", "desired", "mean"]
LIMITS = asv.VelocityLimits(linear=0.5, angular=1.0)

SPECIAL_FLOATS = [
    0.0,
    -0.0,
    1.0,
    -1.0,
    float("nan"),
    float("inf"),
    -float("inf"),
    1e300,
    1.7976931348623157e308,
    1e-300,
    5e-324,
    2.2250738585072014e-308,
    1e-12,
    1e12,
]
_finite_pos = st.floats(min_value=0.0, max_value=1.7976931348623157e308, allow_nan=False)
ANY_VALUE = st.one_of(
    st.sampled_from(SPECIAL_FLOATS),
    st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True),
    _finite_pos,
    st.floats(min_value=1e-310, max_value=1e-290),
    st.integers(min_value=-(10**6), max_value=10**12),
    st.builds(np.float64, _finite_pos),
    st.builds(np.float32, st.floats(0, 2.0**100, width=32)),
    st.builds(np.int64, st.integers(-(2**62), 2**62)),
    st.sampled_from([None, "", "abc", "1.5", "nan", "-3", [], (1.0,), {}, object(), 1j]),
)


def _servo(task, estimate, mode, e_star=1.0, rho_star=1.0, min_energy=0.0):
    servo = asv.Servo(
        asv.MicPair(), task=task, estimate=estimate, interaction=mode, min_energy=min_energy
    )
    servo.set_desired(rho=rho_star, energy=e_star)
    return servo


def _check_outcome(servo, left, right):
    """Either a finite, bounded Command or an EnergyInputError naming the bad channel."""
    try:
        step = servo.step(left=left, right=right)
    except EnergyInputError as exc:
        assert isinstance(exc, ValueError)
        msg = str(exc)
        assert msg.startswith("left ") or msg.startswith("right "), msg
        bad = msg.split()[0]
        # The named channel really is bad on its own.
        probe = {"left": (left, 1.0), "right": (1.0, right)}[bad]
        with pytest.raises(EnergyInputError, match=f"^{bad} "):
            servo.step(left=probe[0], right=probe[1])
        return None
    cmd = step.command
    assert isinstance(cmd, asv.Command)
    assert type(cmd.u) is float and type(cmd.omega) is float
    assert math.isfinite(cmd.u) and math.isfinite(cmd.omega)
    assert abs(cmd.u) <= LIMITS.linear and abs(cmd.omega) <= LIMITS.angular
    assert servo.command(left=left, right=right) == cmd
    if step.stopped:
        assert cmd == (0.0, 0.0)
    return step


@settings(max_examples=300, deadline=None, derandomize=True)
@given(
    left=ANY_VALUE,
    right=ANY_VALUE,
    task=st.sampled_from(TASK_NAMES),
    estimate=st.sampled_from(ESTIMATES),
    mode=st.sampled_from(MODES),
    e_star=st.sampled_from([1.0, 1e-300, 5e-324, 1e300, 1.7e308, 3.2e-7]),
)
def test_any_input_gives_finite_bounded_command_or_clear_error(
    left, right, task, estimate, mode, e_star
):
    _check_outcome(_servo(task, estimate, mode, e_star=e_star), left, right)


@settings(max_examples=150, deadline=None, derandomize=True)
@given(
    left=st.floats(0, 1e308),
    right=st.floats(0, 1e308),
    task=st.sampled_from(TASK_NAMES),
    estimate=st.sampled_from(ESTIMATES),
    mode=st.sampled_from(MODES),
    e_star=st.floats(5e-324, 1e308),
    rho_star=st.floats(1e-6, 1e6),
    min_energy=st.sampled_from([0.0, 1e-12, 1.0]),
)
def test_nonnegative_finite_input_never_raises(
    left, right, task, estimate, mode, e_star, rho_star, min_energy
):
    servo = _servo(task, estimate, mode, e_star=e_star, rho_star=rho_star, min_energy=min_energy)
    step = _check_outcome(servo, left, right)
    assert step is not None


@pytest.mark.parametrize("task", TASK_NAMES)
@pytest.mark.parametrize("estimate", ESTIMATES, ids=["fixed", "circle"])
@pytest.mark.parametrize("mode", MODES)
def test_special_value_grid(task, estimate, mode):
    values = [*SPECIAL_FLOATS, 3, np.float32(2.5), np.int16(7), np.float64(1e-200)]
    for e_star in (1.0, 1e-300, 1e300):
        servo = _servo(task, estimate, mode, e_star=e_star)
        for left in values:
            for right in values:
                _check_outcome(servo, left, right)


@pytest.mark.parametrize(
    ("bad", "reason"),
    [
        (-1.0, ">= 0"),
        (-1e-300, ">= 0"),
        (float("nan"), "finite"),
        (float("inf"), "finite"),
        (-float("inf"), "finite"),
        (None, "real number"),
        ("abc", "real number"),
        ([1.0, 2.0], "real number"),
        (1 + 2j, "real number"),
    ],
)
@pytest.mark.parametrize("channel", ["left", "right"])
def test_bad_energy_raises_naming_the_channel(bad, reason, channel):
    servo = _servo("ild+energy", asv.FixedEstimate(), "current")
    kwargs = {"left": 1.0, "right": 1.0, channel: bad}
    with pytest.raises(EnergyInputError, match=f"^{channel} energy .*{reason}"):
        servo.command(**kwargs)
    with pytest.raises(ValueError):
        servo.step(**kwargs)


def test_huge_python_int_raises_energy_input_error():
    # BUG: float(10**400) raises OverflowError, which check_energy does not catch.
    servo = _servo("ild+energy", asv.FixedEstimate(), "current")
    for big in (10**400, -(10**400), Fraction(10**400, 3)):
        with pytest.raises(EnergyInputError, match="^left "):
            servo.command(left=big, right=1.0)
        with pytest.raises(EnergyInputError, match="^right "):
            servo.command(left=1.0, right=big)


def test_numpy_complex_energy_is_rejected_not_truncated():
    # BUG: float(np.complex128(1+1j)) silently drops the imaginary part (ComplexWarning),
    # whereas a Python complex is rejected as "not a real number".
    servo = _servo("ild+energy", asv.FixedEstimate(), "current")
    with pytest.raises(EnergyInputError, match="^left "):
        servo.command(left=1 + 1j, right=1.0)
    with pytest.raises(EnergyInputError, match="^left "):
        servo.command(left=np.complex128(1 + 1j), right=1.0)


# -- silence ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("task", TASK_NAMES)
@pytest.mark.parametrize("mode", MODES)
def test_silence_and_silent_channel(task, mode):
    servo = _servo(task, asv.FixedEstimate(), mode)
    for zero in (0.0, -0.0, 0, np.float64(0.0)):
        step = servo.step(left=zero, right=zero)
        assert step.status is asv.ServoStatus.NO_SIGNAL
        assert step.command == (0.0, 0.0) and step.stopped
        for other in (1.0, 1e-300, 1e300):
            for left, right in ((zero, other), (other, zero)):
                step = servo.step(left=left, right=right)
                assert step.status is asv.ServoStatus.SILENT_CHANNEL
                assert step.command == (0.0, 0.0) and step.stopped


def test_min_energy_sets_the_silence_floor():
    servo = _servo("ild+energy", asv.FixedEstimate(), "current", min_energy=1e-6)
    assert servo.step(left=1e-6, right=5e-7).status is asv.ServoStatus.NO_SIGNAL
    assert servo.step(left=1e-6, right=1.0).status is asv.ServoStatus.SILENT_CHANNEL
    assert servo.step(left=1.0, right=1e-7).status is asv.ServoStatus.SILENT_CHANNEL
    assert not servo.step(left=2e-6, right=1.0).stopped
    with pytest.raises(EnergyInputError):
        asv.Servo(asv.MicPair(), min_energy=-1.0)


# -- configuration errors --------------------------------------------------------------------------
@pytest.mark.parametrize("task", ["energy", "energy-pinv", "ild+energy"])
def test_energy_task_without_desired_energy_raises_runtime_error(task):
    servo = asv.Servo(asv.MicPair(), task=task)
    with pytest.raises(RuntimeError, match="desired energy"):
        servo.command(left=1.0, right=1.0)
    servo.set_desired(rho=1.0)  # rho only: still no energy
    with pytest.raises(RuntimeError):
        servo.step(left=1.0, right=2.0)
    servo.set_desired(energy=1.0)
    assert servo.command(left=1.0, right=1.0) == (0.0, 0.0)


@pytest.mark.parametrize("task", ["ild", "ild-pinv"])
def test_ild_task_needs_no_desired_energy(task):
    cmd = asv.Servo(asv.MicPair(), task=task).command(left=1.0, right=2.0)
    assert math.isfinite(cmd.omega) and cmd.omega != 0.0


@pytest.mark.parametrize("name", ["", "ILD", "ild+energy ", "position", "energy+ild"])
def test_bad_task_name_lists_valid_ones(name):
    with pytest.raises(ValueError) as info:
        asv.Servo(asv.MicPair(), task=name)
    for valid in asv.TASKS:
        assert repr(valid) in str(info.value)


def test_bad_interaction_mode_raises():
    with pytest.raises(ValueError):
        asv.Servo(asv.MicPair(), interaction="middle")


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf")])
def test_bad_desired_values_raise(bad):
    servo = asv.Servo(asv.MicPair())
    with pytest.raises(ValueError):
        servo.set_desired(rho=bad)
    with pytest.raises(ValueError):
        servo.set_desired(energy=bad)


def test_teach_from_silence_raises():
    servo = asv.Servo(asv.MicPair())
    for left, right in ((0.0, 0.0), (0.0, 1.0), (1.0, 0.0)):
        with pytest.raises(ValueError, match="silence"):
            servo.teach(left=left, right=right)
    with pytest.raises(EnergyInputError, match="^right "):
        servo.teach(left=1.0, right=float("nan"))


# -- CircleEstimate --------------------------------------------------------------------------------
@settings(max_examples=200, deadline=None, derandomize=True)
@given(
    log_rho=st.floats(-6, 6).filter(lambda v: v != 0.0),
    depth=st.floats(0.01, 10.0),
    spacing=st.floats(0.05, 1.0),
    max_fraction=st.floats(0.05, 0.95),
)
def test_circle_estimate_lies_on_circle_c(log_rho, depth, spacing, max_fraction):
    rho = 10.0**log_rho
    if rho == 1.0:
        return
    d = spacing
    est = asv.CircleEstimate(depth=depth, max_fraction=max_fraction).estimate(rho, d)
    # Circle C of eq. (19) with E1 = rho, E2 = 1 (rho = E1 / E2).
    c_x = 0.5 * d * (rho + 1) / (rho - 1)
    c_r = d * math.sqrt(rho) / abs(rho - 1)
    assert 0.0 < est.y <= c_r
    assert est.y <= max_fraction * c_r * (1 + 1e-12) or est.y == pytest.approx(depth)
    assert est.y <= depth
    assert (est.x - c_x) ** 2 + est.y**2 == pytest.approx(c_r**2, rel=1e-9)
    assert math.hypot(est.x, est.y) > 0.5 * d
    assert math.copysign(1.0, est.x) == math.copysign(1.0, rho - 1.0) and est.x != 0.0
    # The ILD of eq. (10) at the estimate is the measured one (the point is on C).
    l1_sq = (est.x - d / 2) ** 2 + est.y**2
    l2_sq = (est.x + d / 2) ** 2 + est.y**2
    assert l2_sq / l1_sq == pytest.approx(rho, rel=1e-6)


@pytest.mark.parametrize("rho", [1.0 + 1e-15, 1.0 - 1e-15, 1.0 + 1e-9, 1e-6, 1e6, 1e12, 1e-12])
def test_circle_estimate_extremes_are_finite_and_valid(rho):
    d = 0.31
    est = asv.CircleEstimate().estimate(rho, d)
    assert math.isfinite(est.x) and math.isfinite(est.y)
    assert est.y > 0
    assert math.hypot(est.x, est.y) > 0.5 * d
    assert math.copysign(1.0, est.x) == math.copysign(1.0, rho - 1.0)


def test_circle_estimate_bisector_at_rho_one():
    assert asv.CircleEstimate(depth=2.5).estimate(1.0, 0.31) == (0.0, 2.5)


def test_fixed_estimate_sign_rule():
    est = asv.FixedEstimate(depth=2.0, lateral=0.7)
    assert est.estimate(3.0, 0.31) == (0.7, 2.0)
    assert est.estimate(0.2, 0.31) == (-0.7, 2.0)
    assert est.estimate(1.0, 0.31) == (0.0, 2.0)


@pytest.mark.parametrize("kwargs", [{"depth": 0}, {"max_fraction": 1.0}, {"margin": -0.1}])
def test_circle_estimate_rejects_bad_parameters(kwargs):
    with pytest.raises(ValueError):
        asv.CircleEstimate(**kwargs)
