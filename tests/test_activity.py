"""Activity detection and the noise floor (sensing/activity.py, sensing/noise_floor.py):
hysteresis, the floor learned in silences only, and honest state inside the servo."""

from __future__ import annotations

import copy
import math
import pickle

import pytest

import auralservo as asv
from auralservo.sensing.activity import ActivityDetector
from auralservo.sensing.noise_floor import NoiseFloor

NOISE, SIGNAL = 0.01, 1.0


def feed(detector: ActivityDetector, levels):
    state = detector.start()
    return state, [state.update(detector, v, v) for v in levels]


def test_the_source_is_heard_after_attack_windows_and_silence_learns_the_floor():
    det = ActivityDetector(attack=2)
    state, heard = feed(det, [NOISE] * 5 + [SIGNAL] * 4 + [NOISE] * 20)
    assert heard[:5] == [False] * 5
    assert heard[5] is False  # one window above is not enough (attack = 2)
    assert heard[6] and heard[7] and heard[8]  # two windows above: active, and heard
    assert not any(heard[9:])  # a window at the floor is never servoed on
    assert state.floor.left == pytest.approx(NOISE)  # the bursts did not enter the floor


def test_hysteresis_keeps_the_source_active_through_a_short_dip():
    det = ActivityDetector(hangover=0.3, period=0.05)
    levels = [NOISE] * 3 + [SIGNAL] * 5 + [NOISE] * 3 + [SIGNAL] * 3
    state = det.start()
    actives = []
    for v in levels:
        state.update(det, v, v)
        actives.append(state.active)
    assert actives[8:11] == [True, True, True]  # 0.15 s dip < hangover: still active
    state2, _ = feed(det, [NOISE] * 3 + [SIGNAL] * 5 + [NOISE] * 10)
    assert not state2.active  # a silence longer than the hangover ends it


def test_a_window_that_straddles_the_end_of_a_burst_is_not_servoed_on():
    det = ActivityDetector(drop_db=1.0)
    _, heard = feed(det, [NOISE] * 3 + [SIGNAL] * 4 + [0.5 * SIGNAL])
    assert heard[6] and not heard[7]  # half the window silent: 3 dB low, held


def test_the_floor_follows_a_change_in_silence_and_subtracts_it():
    floor = NoiseFloor()
    floor.learn(1.0, 2.0, 0.1)
    assert (floor.left, floor.right) == (1.0, 2.0)
    for _ in range(200):
        floor.learn(3.0, 4.0, 0.1)
    assert (floor.left, floor.right) == pytest.approx((3.0, 4.0), rel=1e-3)
    assert floor.subtract(10.0, 4.1, keep=0.01) == pytest.approx((7.0, 0.1))
    assert floor.subtract(1.0, 1.0, keep=0.01) == (0.01, 0.01)  # below the floor: kept > 0
    floor.learn(math.nan, 1.0, 0.1)
    assert floor.left == pytest.approx(3.0, rel=1e-3)  # a non-finite window is ignored


def test_the_detector_configuration_is_checked():
    for bad in ({"on_db": -1.0}, {"off_db": 7.0, "on_db": 6.0}, {"attack": 0},
                {"tau": 0.0}, {"keep": 0.0}, {"hangover": math.inf}):  # fmt: skip
        with pytest.raises(ValueError):
            ActivityDetector(**bad)
    with pytest.raises(TypeError, match="hold"):
        ActivityDetector(hold=1)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="activity"):
        asv.Servo(asv.MicPair(), activity="vad")


def _listening(**kw) -> asv.Servo:
    servo = asv.Servo(asv.MicPair(), activity=ActivityDetector(**kw))
    servo.set_desired(rho=1.0, energy=SIGNAL)
    return servo


def test_the_servo_holds_still_through_silence():
    servo = _listening()
    steps = [servo.step(left=v, right=v) for v in [NOISE] * 5 + [0.5] * 5 + [NOISE] * 3]
    assert all(s.status is asv.ServoStatus.INACTIVE and s.command == (0.0, 0.0)
               for s in steps[:6])  # fmt: skip
    assert steps[6].status is not asv.ServoStatus.INACTIVE and steps[6].command.u > 0
    assert steps[-1].stopped and steps[-1].command == (0.0, 0.0)


def test_subtracting_the_floor_at_teaching_and_at_run_time():
    servo = _listening(subtract=True)
    for _ in range(10):
        servo.learn_noise(left=0.2, right=0.2)
    servo.teach(left=1.2, right=1.2)
    assert servo.desired["energy"] == pytest.approx(1.0)  # the floor is not part of E*
    assert servo.noise_floor == pytest.approx((0.2, 0.2))
    with pytest.raises(RuntimeError, match="activity"):
        asv.Servo(asv.MicPair()).learn_noise(left=1.0, right=1.0)


def test_the_detector_is_honest_state_of_the_servo():
    servo, fresh = _listening(), _listening()
    assert servo == fresh and "activity_state=" in repr(servo)
    for v in [NOISE] * 3 + [0.5] * 3:
        servo.step(left=v, right=v)
    assert servo != fresh and "active=True" in repr(servo)
    for clone in (copy.copy, copy.deepcopy, lambda s: pickle.loads(pickle.dumps(s))):
        twin = clone(servo)
        assert twin == servo
        assert twin.step(left=0.6, right=0.5) == servo.step(left=0.6, right=0.5)
    twin = copy.copy(servo)
    twin.step(left=NOISE, right=NOISE)
    assert twin != servo
    servo.reset()
    assert servo == fresh


def test_activity_never_yields_a_non_finite_command():
    servo = _listening(subtract=True)
    for left, right in [(0.0, 0.0), (1e-300, 1e-300), (1e300, 1e300), (1e-300, 1e300),
                        (1.0, 1.0), (5e307, 1e-320)] * 4:  # fmt: skip
        cmd = servo.command(left=left, right=right)
        assert math.isfinite(cmd.u) and math.isfinite(cmd.omega)
