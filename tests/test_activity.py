"""Activity detection and the noise floor (sensing/activity.py, sensing/noise_floor.py):
hysteresis, the floor learned in silences only, and honest state inside the servo."""

from __future__ import annotations

import copy
import math
import pickle

import numpy as np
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


# -- through a silence: the features predicted from the robot's own motion ------------------
def _energy_servo(**kw) -> asv.Servo:
    servo = asv.Servo(asv.MicPair(), task="energy", activity=ActivityDetector(**kw))
    servo.set_desired(rho=1.0, energy=SIGNAL)
    return servo


def test_predict_keeps_acting_through_a_silence_then_holds():
    hold, predict = _energy_servo(), _energy_servo(silence="predict", max_silence=0.5)
    levels = [NOISE] * 3 + [0.5] * 6 + [NOISE] * 16
    a = [hold.step(left=v, right=v) for v in levels]
    b = [predict.step(left=v, right=v) for v in levels]
    assert a[8].command == b[8].command and b[8].command.u > 0  # heard alike
    silent = range(9, 25)
    assert all(a[k].command == (0.0, 0.0) for k in silent)  # hold: still
    assert all(b[k].status is asv.ServoStatus.INACTIVE for k in silent)
    moving = [b[k].command.u for k in silent if b[k].command.u > 0]
    assert len(moving) == 10  # 0.5 s of the silence predicted through, at 0.05 s
    assert moving == sorted(moving, reverse=True)  # the predicted error shrinks
    assert all(b[k].command == (0.0, 0.0) for k in range(19, 25))  # then it holds


def test_the_prediction_is_the_interaction_model_on_the_commanded_motion():
    """e-hat(t + dt) = e-hat + J-hat u dt: the predicted command equals the law's command
    on that error (closed form for the energy-only task, whose J-hat is 1 x 1)."""
    servo = _energy_servo(silence="predict", predict_tau=0.0)
    for v in [NOISE] * 3 + [0.5] * 6:
        heard = servo.step(left=v, right=v)
    j, e, u = heard.jacobian[0][0], heard.error[0], heard.command.u
    e_next = e + j * u * 0.05
    lam = servo.gain(abs(e_next))
    nxt = servo.step(left=NOISE, right=NOISE)
    assert nxt.command.u == pytest.approx(-lam * e_next / j, rel=1e-9)


def test_predict_is_honest_state_and_never_non_finite():
    servo, fresh = _energy_servo(silence="predict"), _energy_servo(silence="predict")
    for v in [NOISE] * 3 + [0.5] * 4:
        servo.step(left=v, right=v)
    assert servo != fresh and "prediction_state=" in repr(servo)
    twin = pickle.loads(pickle.dumps(servo))
    assert twin == servo and twin.step(left=NOISE, right=NOISE) == servo.step(left=NOISE,
                                                                                right=NOISE)
    servo.reset()
    assert servo == fresh
    for left, right in [(1e-300, 1e300), (1.0, 1.0), (5e307, 1e-320), (NOISE, NOISE)] * 6:
        cmd = servo.command(left=left, right=right)
        assert math.isfinite(cmd.u) and math.isfinite(cmd.omega)


# -- the energy averaged over a syllable's period --------------------------------------------
def _syllables(n: int, depth: float = 0.5, rate: float = 4.0, period: float = 0.05):
    """Window energies of a 4 Hz amplitude-modulated source: (1 + depth sin)^2 averaged
    over each window (closed form of the mean of the square over the window)."""
    out = []
    for k in range(n):
        t = np.linspace(k * period, (k + 1) * period, 201)
        out.append(float(np.mean((1.0 + depth * np.sin(2 * np.pi * rate * t)) ** 2)))
    return out


def test_averaging_over_the_syllable_period_cancels_the_modulation():
    raw = _syllables(80)
    assert 10 * math.log10(max(raw[10:]) / min(raw[10:])) > 6.0  # windows differ by > 6 dB
    det = ActivityDetector(average=0.25)
    state = det.start()
    state.update(det, NOISE, NOISE)
    means = []
    for v in raw:
        if state.update(det, v, v):
            means.append(state.mean_recent()[0])
    assert len(means) >= 75  # the troughs are heard: the drop rule reads the average
    truth = 1.0 + 0.5 * 0.5**2  # the mean of (1 + 0.5 sin)^2
    assert all(m == pytest.approx(truth, rel=0.01) for m in means[8:])
    plain = ActivityDetector()
    _, heard = feed(plain, [NOISE] + raw)
    assert sum(heard) < 0.8 * len(raw)  # window by window, the 1 dB rule drops many


def test_averaging_leaves_out_a_reverberant_tail():
    tail = [10 ** (-0.5 * k) for k in range(1, 6)]  # -5 dB per window after the burst
    det = ActivityDetector(average=0.25)
    state = det.start()
    state.update(det, NOISE, NOISE)
    heard = [state.update(det, v, v) for v in [SIGNAL] * 8 + tail]
    assert all(heard[2:8]) and not any(heard[9:])
    # the tail's first window pulls the average by 0.64 dB (< drop_db) and is in it; the
    # others would pull it further and are left out
    assert state.mean_recent()[0] == pytest.approx((4 * SIGNAL + tail[0]) / 5)


# -- minimum statistics ------------------------------------------------------------------------
def _track(energies, **kw) -> list[float]:
    from auralservo.sensing.noise_floor import MinimumStatistics

    m, out = MinimumStatistics(), []
    for left, right in energies:
        out.append(m.update(left, right, 0.05, 0.15, 3.0, **kw)[0])
    return out


@pytest.mark.parametrize("dof", [8, 32, 2560])
def test_minimum_statistics_with_bias_compensation_finds_the_noise_power(dof):
    """Window energies of Gaussian noise (chi-square with ``dof`` degrees, mean 1): the
    minimum of the smoothed power lies below the mean; divided by its expected shortfall
    it is within 6 % of it (Monte Carlo reference: the true mean)."""
    rng = np.random.default_rng(3)
    e = rng.chisquare(dof, size=(3000, 2)) / dof
    plain = float(np.mean(_track(e, bias=False)[400:]))
    compensated = float(np.mean(_track(e, bias=True)[400:]))
    assert abs(compensated - 1.0) < 0.06
    assert compensated > plain  # the minimum alone is biased low
    if dof <= 32:
        assert plain < 0.85


def test_minimum_statistics_needs_no_known_silence_only_a_pause():
    rng = np.random.default_rng(5)
    noise = rng.chisquare(64, size=(400, 2)) / 64 * 0.1
    talk = np.where((np.arange(400) // 20) % 2 == 0, 1.0, 0.0)[:, None]  # 1 s on, 1 s off
    floor = _track(noise + talk, bias=True)
    assert floor[0] > 1.0  # the first window is the talker: it cannot be told from noise
    assert all(abs(f / 0.1 - 1.0) < 0.15 for f in floor[100:])  # each pause finds the floor
    steady = _track(noise + 1.0, bias=True)  # a source that never pauses
    assert steady[-1] > 1.0  # ... is the minimum itself


def test_a_gated_minimum_keeps_the_floor_while_a_source_sounds_on():
    noise = [(0.1, 0.1)] * 40 + [(2.0, 2.0)] * 200  # a pause, then a long sound
    for gated, expected in ((True, 0.1), (False, 2.0)):
        det = ActivityDetector(floor="minimum", gated=gated, span=3.0)
        state = det.start()
        for left, right in noise:
            state.update(det, left, right)
        assert state.floor.left == pytest.approx(expected, rel=0.05)
        assert state.active is gated  # ungated, the sound became the floor: "silent"


def test_the_new_activity_settings_are_checked():
    for bad in ({"silence": "coast"}, {"floor": "median"}, {"max_silence": -1.0},
                {"average": -0.1}, {"span": 0.0}, {"predict_tau": math.nan}):  # fmt: skip
        with pytest.raises(ValueError):
            ActivityDetector(**bad)
    with pytest.raises(TypeError, match="bias"):
        ActivityDetector(bias="yes")  # type: ignore[arg-type]
