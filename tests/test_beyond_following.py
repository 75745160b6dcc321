"""Following without lag (issue: beyond the paper, part 1): the source's part of de/dt,
filtered and fed forward, as visual servoing does for a moving target."""

from __future__ import annotations

import copy
import math
import pickle

import numpy as np
import pytest

import auralservo as asv
from auralservo.core.feedforward import FeedForward, FeedForwardState
from auralservo.experiments.build import run_scenario
from auralservo.experiments.schema import ScenarioError, load_scenario

#: The robot has caught up with the source after this long (it starts 1.1 m behind it).
CAUGHT_UP_S = 30.0
OTHER_MICS = {"robot.mics.spacing": 0.18, "robot.mics.offset": -0.12}


def _hall(feedforward: bool, **overrides):
    sc = load_scenario("hall-following").with_overrides(
        **{"servo.feedforward.enabled": feedforward, **overrides}
    )
    result = run_scenario(sc)
    caught = result.t >= CAUGHT_UP_S
    return (
        float(np.mean(np.abs(result.distance[caught] - 0.8))),
        float(np.mean(np.abs(result.bearing_deg[caught]))),
        float(result.distance.max()),
        result,
    )


@pytest.mark.parametrize("mics", [{}, OTHER_MICS], ids=["paper-mics", "other-mics"])
def test_feedforward_follows_the_walking_source_within_the_bar(mics):
    distance_error, bearing_error, farthest, result = _hall(True, **mics)
    assert result.end_reason == "timeout"  # no wall hit over the whole lap
    assert distance_error < 0.1 and bearing_error < 5.0 and farthest < 1.5


@pytest.mark.parametrize("mics", [{}, OTHER_MICS], ids=["paper-mics", "other-mics"])
def test_without_feedforward_the_paper_law_trails_the_source(mics):
    distance_error, bearing_error, _, _ = _hall(False, **mics)
    assert distance_error > 0.2  # it lags: the bar is missed by more than twice


def test_feedforward_in_free_field_removes_most_of_the_lag():
    from auralservo.simulation.driver import simulate, teach_servo
    from auralservo.simulation.listeners import FreeFieldListener
    from auralservo.simulation.trajectories import make_trajectory

    path = make_trajectory("waypoints", points=[[0, 0], [6, 0]], speed=0.15, start_time=2.0)
    errors = []
    for ff in (None, FeedForward()):
        servo = asv.Servo(asv.MicPair(), feedforward=ff)
        listener = FreeFieldListener()
        teach_servo(servo, listener, path, 0.8, rng=0)
        r = simulate(servo, listener, path, (-1.1, 0.0, 0.0), duration=40.0,
                     desired_distance=0.8, rng=1)  # fmt: skip
        errors.append(float(np.mean(r.distance[r.t > 20] - 0.8)))
    assert errors[0] > 0.1 and abs(errors[1]) < 0.2 * errors[0]


def test_the_filter_finds_a_constant_drift_and_subtracts_the_robot_s_part():
    config = FeedForward(period=0.1, alpha=0.5, beta=0.1)
    state = config.start()
    for k in range(300):  # e = 0.3 t of which the robot's commands cause 0.1 t
        state.update(config, (0.3 * 0.1 * k,), (0.1,))
    assert state.rate[0] == pytest.approx(0.2, rel=1e-3)


def test_a_silence_coasts_on_the_rate_averaged_over_the_heard_windows():
    config = FeedForward(period=0.05, alpha=0.5, beta=0.05, smooth=1.0)
    state = config.start()
    rng = np.random.default_rng(0)
    for k in range(400):  # a drift of 0.1 per second, each window off by up to 0.05
        state.update(config, (0.1 * 0.05 * k + rng.uniform(-0.05, 0.05),))
    last = state.rate[0]
    state.commanded(((1.0,),), (0.0,), 1.0)
    state.take()
    state.predict(config, ())
    # The last window's rate is thrown by its own fluctuation; the average is not.
    assert abs(last - 0.1) > 2 * abs(state.rate[0] - 0.1)
    assert state.rate[0] == pytest.approx(0.1, abs=0.02)
    heard = state.rate
    state.take()
    state.predict(config, ())  # later silent periods go on from the same rate
    assert state.rate == heard


def test_feedforward_configuration_is_checked():
    for bad in ({"period": 0.0}, {"alpha": 0.0}, {"alpha": 1.5}, {"beta": 1.0},
                {"max_rate": -1.0}, {"smooth": 0.0}):  # fmt: skip
        with pytest.raises(ValueError):
            FeedForward(**bad)
    with pytest.raises(TypeError, match="beta"):
        FeedForward(beta="0.1")  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="feedforward"):
        asv.Servo(asv.MicPair(), feedforward=0.1)  # type: ignore[arg-type]
    with pytest.raises(ScenarioError, match="servo.feedforward.beta"):
        load_scenario("hall-following").with_overrides(**{"servo.feedforward.beta": 2.0})


def _fed(**kw) -> asv.Servo:
    servo = asv.Servo(asv.MicPair(), feedforward=FeedForward(), **kw)
    servo.set_desired(rho=1.0, energy=1.0)
    return servo


def test_the_filter_is_honest_state_of_the_servo():
    servo = _fed()
    fresh = _fed()
    assert servo == fresh and "feedforward_state=" in repr(servo)
    for k in range(20):
        servo.step(left=0.5 + 0.01 * k, right=0.6)
    assert servo != fresh and "steps=20" in repr(servo)
    for clone in (copy.copy, copy.deepcopy, lambda s: pickle.loads(pickle.dumps(s))):
        twin = clone(servo)
        assert twin == servo
        assert twin.step(left=0.8, right=0.7) == servo.step(left=0.8, right=0.7)
    twin = copy.deepcopy(servo)
    twin.step(left=0.9, right=0.7)
    assert twin != servo  # the copy's filter is its own
    servo.reset()
    assert servo == fresh and servo.desired == fresh.desired


def test_feedforward_never_outputs_a_non_finite_command():
    servo = _fed()
    for left, right in [(1e-300, 1e300), (1e300, 1e-300), (0.0, 1.0), (1.0, 1.0), (5e307, 5e307),
                        (1e-320, 1e-320), (2.0, 1e-9)] * 5:  # fmt: skip
        cmd = servo.command(left=left, right=right)
        assert math.isfinite(cmd.u) and math.isfinite(cmd.omega)
    state = FeedForwardState()
    state.commanded(((1e308, 1e308),), (1e308, 1e308), 0.45)
    assert state.robot_rate == ()  # an overflowing rate is not kept


def test_a_stop_forgets_the_last_command_s_rate():
    servo = _fed()
    servo.step(left=0.2, right=0.3)
    servo.step(left=0.0, right=0.0)  # no signal: the robot stops
    assert servo._ff.robot_rate == ()  # type: ignore[union-attr]
