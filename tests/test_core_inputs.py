"""Bad input to the control core gets a clear error naming the parameter, and a rejected call
changes nothing; the law's edge cases (overflow, underflow, singular 1x1) stay defined."""

from __future__ import annotations

import math

import numpy as np
import pytest

import auralservo as asv
from auralservo.core.estimates import sign
from auralservo.core.law import saturate, solve

NOT_REAL = ["1.0", b"2", True, np.bool_(True), 1 + 0j, np.complex128(2.0), None, [1.0]]


def taught(**kw) -> asv.Servo:
    s = asv.Servo(asv.MicPair(), **kw)
    s.set_desired(rho=1.0, energy=1.0)
    return s


def test_a_rejected_set_desired_leaves_the_servo_exactly_as_it_was():
    s = asv.Servo(asv.MicPair(), interaction="desired")
    s.set_desired(rho=1.0, energy=1.0)
    before_repr, before_step = repr(s), s.step(left=1.0, right=1.5)
    with pytest.raises(ValueError, match="desired energy"):
        s.set_desired(rho=2.0, energy=-1.0)
    assert s.desired == {"rho": 1.0, "energy": 1.0}
    assert repr(s) == before_repr
    assert s.step(left=1.0, right=1.5) == before_step
    assert s.step(left=1.0, right=1.0).error == (0.0, 0.0)


def test_a_rejected_teach_leaves_the_servo_as_it_was():
    s = taught()
    with pytest.raises(ValueError):
        s.teach(left=1.0, right=2.0, rho=10**400)
    with pytest.raises(ValueError, match="silence"):
        s.teach(left=0.0, right=1.0)
    assert s.desired == {"rho": 1.0, "energy": 1.0}


@pytest.mark.parametrize("bad", NOT_REAL)
def test_energies_must_be_real_numbers(bad):
    s = taught()
    with pytest.raises(asv.EnergyInputError, match="^left energy must be a real number"):
        s.command(left=bad, right=1.0)
    with pytest.raises(asv.EnergyInputError, match="^right energy must be a real number"):
        s.step(left=1.0, right=bad)
    with pytest.raises(asv.EnergyInputError, match="^left energy"):
        s.teach(left=bad, right=1.0)


@pytest.mark.parametrize("bad", NOT_REAL)
def test_desired_values_must_be_real_numbers(bad):
    s = taught()
    with pytest.raises((TypeError, ValueError), match="desired rho"):
        s.set_desired(rho=bad, energy=1.0)
    if bad is not None:  # energy=None keeps the energy taught earlier
        with pytest.raises((TypeError, ValueError), match="desired energy"):
            s.set_desired(rho=1.0, energy=bad)
    assert s.desired == {"rho": 1.0, "energy": 1.0}


def test_numpy_scalars_are_real_numbers():
    s = taught()
    a = s.step(left=np.float32(1.0), right=np.float64(2.0))
    b = s.step(left=1.0, right=2.0)
    assert a.command == pytest.approx(b.command)
    s.set_desired(rho=np.float64(1.0), energy=np.int64(2))
    assert s.desired == {"rho": 1.0, "energy": 2.0}


@pytest.mark.parametrize(
    "build, name",
    [
        (lambda v: asv.ConstantGain(v), "value"),
        (lambda v: asv.AdaptiveGain(at_zero=v), "at_zero"),
        (lambda v: asv.VelocityLimits(v, 1.0), "linear velocity limit"),
        (lambda v: asv.VelocityLimits(1.0, v), "angular velocity limit"),
        (lambda v: asv.FixedEstimate(depth=v), "depth"),
        (lambda v: asv.CircleEstimate(max_fraction=v), "max_fraction"),
        (lambda v: asv.CircleEstimate(margin=v), "margin"),
        (lambda v: asv.MicPair(spacing=v), "spacing"),
        (lambda v: asv.MicPair(offset=v), "offset"),
        (lambda v: asv.Pose(v, 0.0, 0.0), "x"),
    ],
)
@pytest.mark.parametrize("bad", [*NOT_REAL, 10**400, math.nan, math.inf])
def test_constructors_check_their_parameters_and_name_them(build, name, bad):
    with pytest.raises((TypeError, ValueError), match=f"^{name} must"):
        build(bad)


@pytest.mark.parametrize("bad", [1.0, 0.0, True, 1 + 0j, "0", 2, -1, None])
def test_left_channel_must_be_the_integer_0_or_1(bad):
    with pytest.raises((TypeError, ValueError), match="^left_channel must"):
        asv.MicPair(left_channel=bad)


def test_left_channel_takes_numpy_integers():
    mics = asv.MicPair(left_channel=np.int64(1))
    assert mics.left_channel == 1 and type(mics.left_channel) is int
    assert asv.frame_energies(np.array([[1.0, 2.0]]), mics) == (4.0, 1.0)


@pytest.mark.parametrize("value", [np.float64(2.0), np.float32(0.5), np.int64(-3), 2, 0.0])
def test_sign_takes_numpy_scalars(value):
    assert sign(value) == float(np.sign(value))
    assert asv.FixedEstimate().estimate(np.float64(2.0), 0.31) == asv.SourceEstimate(1.0, 1.0)


def test_saturation_keeps_the_direction_when_the_scale_overflows():
    s = taught(gain=asv.ConstantGain(1e306), limits=asv.VelocityLimits(1e-3, 1e-3))
    step = s.step(left=1.0, right=2.0)
    free = taught(gain=asv.ConstantGain(1.0), limits=asv.VelocityLimits(1e300, 1e300))
    raw = free.step(left=1.0, right=2.0).command
    assert step.status is asv.ServoStatus.SATURATED
    assert max(abs(step.command.u), abs(step.command.omega)) == pytest.approx(1e-3)
    assert step.command.u * raw.omega == pytest.approx(step.command.omega * raw.u, rel=1e-9)
    assert step.command.omega < 0  # towards the louder right side
    cmd, saturated = saturate(1e308, -1e308, asv.VelocityLimits(1e-300, 1e-300))
    assert saturated and cmd == pytest.approx((1e-300, -1e-300))


def test_a_vanishing_gain_has_a_status_of_its_own():
    s = taught()
    # Right about 27 dB louder: the paper's gain underflows, the command is exactly zero.
    step = s.step(left=1.0, right=10**2.7)
    assert step.command == (0.0, 0.0) or max(map(abs, step.command)) < 1e-12
    assert step.status is asv.ServoStatus.GAIN_VANISHED
    assert not step.stopped  # nothing stops the robot on purpose: the gain is too small
    assert taught().step(left=1.0, right=1.0).status is asv.ServoStatus.OK  # e = 0: ok


def test_the_one_by_one_law_is_checked_for_singularity_like_the_two_by_two():
    # The same scale-relative threshold: j^2 against the whole row's squared norm.
    sol = solve(((1e-9,),), (1.0,), scale=1.0)
    assert sol.damped and sol.rank == 0 and math.isfinite(sol.q[0]) and abs(sol.q[0]) < 1e-5
    sol = solve(((0.5,),), (1.0,), scale=1.0)
    assert not sol.damped and sol.q == (2.0,)
    sol = solve(((1e-9, 0.0), (0.0, 1e-9)), (1.0, 1.0), scale=2.0)
    assert sol.damped


def test_the_orientation_task_reports_singular_where_its_jacobian_vanishes():
    # The ILD-only rotation task's scalar J changes sign near rho = 5.09 (README): there the
    # servo damps and says so instead of dividing by nearly zero.
    s = taught(task="ild")
    rhos = np.linspace(4.9, 5.3, 4001)
    steps = [s.step(left=1.0, right=float(r)) for r in rhos]
    singular = [st for st in steps if st.status is asv.ServoStatus.SINGULAR]
    assert singular, "no step near the sign change was flagged"
    for st in steps:
        assert math.isfinite(st.command.omega) and abs(st.command.omega) <= 1.0


def test_the_gain_can_read_the_velocity_norm_as_vipss_does():
    e = taught()
    v = taught(gain_norm="velocity")
    a, b = e.step(left=1.0, right=1.5), v.step(left=1.0, right=1.5)
    assert a.gain == pytest.approx(e.gain(max(abs(x) for x in a.error)))
    # ||J^+ e||_inf: the command divided by -lambda is J^+ e.
    q = (b.command.u / -b.gain, b.command.omega / -b.gain)
    assert b.gain == pytest.approx(v.gain(max(abs(x) for x in q)))
    assert a.gain != pytest.approx(b.gain)
    with pytest.raises(ValueError, match="gain_norm must be one of"):
        asv.Servo(asv.MicPair(), gain_norm="l2")
