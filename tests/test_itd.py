"""The ITD feature: GCC-PHAT from audio, its sign in the project's frames, its interaction
rows against finite differences on the simulated robot, its plumbing through the listeners,
the world and the servo, and the energy engine's fluctuation model against the signal
engine."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from auralservo.acoustics.itd import ITDFluctuation, geometric_itd
from auralservo.core.geometry import MicPair
from auralservo.core.interaction import (
    ITD_UNIT,
    SPEED_OF_SOUND,
    apply_robot_jacobian,
    ild_from_geometry,
    itd_from_geometry,
    itd_row,
)
from auralservo.core.paper import SAMPLE_RATE, WINDOW_LENGTH
from auralservo.core.servo import Servo, ServoStatus
from auralservo.experiments.build import ScenarioBuild
from auralservo.experiments.schema import load_scenario, parse_scenario
from auralservo.loop import Observation
from auralservo.sensing.itd import ITDEstimator, gcc_phat_itd, max_itd
from auralservo.simulation.listeners import FreeFieldListener, listener_itd
from auralservo.simulation.robot import Unicycle

FS = SAMPLE_RATE
MICS = MicPair(spacing=0.31, offset=0.30)


def _delayed(delay_samples: float, n: int = WINDOW_LENGTH, seed: int = 0) -> np.ndarray:
    """White noise, the left channel delayed by ``delay_samples`` (fractional, by FFT)."""
    x = np.random.default_rng(seed).standard_normal(4 * n)
    f = np.fft.rfftfreq(len(x))
    y = np.fft.irfft(np.fft.rfft(x) * np.exp(-2j * np.pi * f * delay_samples), len(x))
    return np.stack([y[n : 2 * n], x[n : 2 * n]], axis=1)


# -- GCC-PHAT ---------------------------------------------------------------------------------
@pytest.mark.parametrize("delay", [0.0, 0.37, -3.5, 12.25, -40.8])
def test_gcc_phat_finds_a_fractional_delay_to_a_twentieth_of_a_sample(delay):
    tau = gcc_phat_itd(_delayed(delay), FS, 0.31)
    assert abs(tau * FS - delay) < 0.05


def test_gcc_phat_stays_in_the_physical_range():
    limit = max_itd(0.31)
    assert limit == pytest.approx(0.31 / SPEED_OF_SOUND)
    # a delay beyond d / c (60 samples > 43.4) is not searched for: the estimate is clipped
    tau = gcc_phat_itd(_delayed(60.0), FS, 0.31)
    assert abs(tau) <= limit


def test_gcc_phat_of_a_silent_channel_is_nan_and_bad_blocks_raise():
    block = _delayed(2.0)
    block[:, 1] = 0.0
    assert math.isnan(gcc_phat_itd(block, FS, 0.31))
    with pytest.raises(ValueError, match="block"):
        gcc_phat_itd(np.zeros((10, 3)), FS, 0.31)
    with pytest.raises(ValueError, match="finite"):
        gcc_phat_itd(np.full((100, 2), np.nan), FS, 0.31)
    with pytest.raises(ValueError, match="spacing"):
        gcc_phat_itd(block, FS, 0.0)


def test_the_streaming_estimator_reads_the_last_full_window():
    block = _delayed(5.0, n=3 * WINDOW_LENGTH)
    est = ITDEstimator(FS, 0.31, WINDOW_LENGTH)
    assert math.isnan(est.update(block[:1000]))
    tau = est.update(block[1000:3000])
    assert tau * FS == pytest.approx(5.0, abs=0.05)


# -- the sign convention and the rows ---------------------------------------------------------
def test_a_source_on_the_right_gives_a_positive_itd_as_it_gives_rho_above_one():
    # x_M points to the right microphone M1 (DESIGN 2)
    assert itd_from_geometry(1.0, 1.0, 0.31) > 0
    assert ild_from_geometry(1.0, 1.0, 0.31) > 1
    assert itd_from_geometry(-1.0, 1.0, 0.31) == pytest.approx(-itd_from_geometry(1.0, 1.0, 0.31))
    assert itd_from_geometry(0.0, 2.0, 0.31) == 0.0
    # in the world: the robot at the origin facing +x, a source at its right (-y)
    mics = Unicycle(MICS).microphones_xyz(np.array([0.0, 0.0, 0.0]))
    assert geometric_itd(mics, np.array([1.0, -1.0, mics[0, 2]])) > 0


def _source_in_mic_frame(pose: np.ndarray, src: np.ndarray) -> tuple[float, float]:
    """(x_M, y_M) of the source in F_m: x_M to the right, y_M forward, origin at M."""
    th = pose[2]
    mid = pose[:2] + MICS.offset * np.array([math.cos(th), math.sin(th)])
    rel = src - mid
    return float(rel @ [math.sin(th), -math.cos(th)]), float(rel @ [math.cos(th), math.sin(th)])


@pytest.mark.parametrize("src", [(2.0, 0.5), (1.0, -1.5), (-0.8, 1.2), (0.3, 3.0)])
@pytest.mark.parametrize("command", [(0.3, 0.0), (0.0, 0.7), (0.2, -0.5)])
def test_the_itd_row_times_j_r_matches_finite_differences_on_the_robot(src, command):
    robot = Unicycle(MICS)
    pose = np.array([0.2, -0.1, 0.4])
    src = np.array(src)
    h = 1e-5
    x, y = _source_in_mic_frame(pose, src)
    before = itd_from_geometry(x, y, MICS.spacing) / ITD_UNIT
    after_pose = robot.integrate(pose, command, h)
    after = itd_from_geometry(*_source_in_mic_frame(after_pose, src), MICS.spacing) / ITD_UNIT
    measured = (after - before) / h
    j_u, j_w = apply_robot_jacobian(itd_row(x, y, MICS.spacing), MICS.offset)
    predicted = j_u * command[0] + j_w * command[1]
    assert predicted == pytest.approx(measured, rel=1e-3, abs=1e-6)
    # and the world's 3-D geometry (microphones and source at one height) agrees with F_m
    mics = robot.microphones_xyz(pose)
    tau_world = geometric_itd(mics, np.array([*src, mics[0, 2]]))
    assert tau_world == pytest.approx(before * ITD_UNIT, rel=1e-9, abs=1e-15)


def test_the_approximated_row_at_the_estimate_keeps_the_sign_of_the_turn():
    # omega-column of J-hat at the paper's fixed estimates, for a source on either side
    for x_hat in (1.0, -1.0):
        _, j_w = apply_robot_jacobian(itd_row(x_hat, 1.0, MICS.spacing), MICS.offset)
        assert j_w > 0  # turning counter-clockwise moves any frontal source to the right


# -- the servo --------------------------------------------------------------------------------
def test_the_itd_task_turns_towards_the_source_and_stops_without_an_itd():
    servo = Servo(MICS, task="itd")
    right = servo.step(left=1.0, right=1.2, itd=3e-4)
    left = servo.step(left=1.2, right=1.0, itd=-3e-4)
    assert right.command.omega < 0 < left.command.omega  # clockwise to a source on the right
    assert right.command.u == 0.0
    for itd in (None, math.nan):
        step = servo.step(left=1.0, right=1.2, itd=itd)
        assert step.status is ServoStatus.NO_SIGNAL and step.command == (0.0, 0.0)
    with pytest.raises(ValueError, match="itd"):
        servo.step(left=1.0, right=1.0, itd=math.inf)
    with pytest.raises(TypeError, match="itd"):
        servo.step(left=1.0, right=1.0, itd="0.1")


def test_tasks_without_the_itd_ignore_it_and_the_stack_of_three_is_solved():
    ild = Servo(MICS, task="ild+energy")
    ild.set_desired(rho=1.0, energy=1.0)
    assert ild.step(left=1.0, right=1.1, itd=math.nan).status is not ServoStatus.NO_SIGNAL
    stack = Servo(MICS, task="ild+itd+energy", ild="log")
    stack.teach(left=1.0, right=1.0, rho=1.0)
    assert stack.desired["itd"] == 0.0
    step = stack.step(left=0.5, right=0.6, itd=2e-4)
    assert len(step.jacobian) == 3 and all(math.isfinite(v) for v in step.command)
    assert step.command.u > 0 and step.command.omega < 0  # too far, source to the right
    stack.set_desired(itd=-1e-4, energy=1.0)
    assert stack.desired["itd"] == -1e-4
    with pytest.raises(ValueError, match="itd"):
        stack.set_desired(itd=1.0)  # seconds: one second is no ITD


# -- listeners and the world ------------------------------------------------------------------
def test_the_free_field_world_observes_the_geometric_itd():
    listener = FreeFieldListener()
    assert math.isnan(listener_itd(listener))
    mics = Unicycle(MICS).microphones_xyz(np.array([0.0, 0.0, 0.5]))
    src = np.array([2.0, 0.0, 0.4])
    listener.hear(0.0, mics, src, 0.0)
    assert listener_itd(listener) == pytest.approx(geometric_itd(mics, src))
    assert math.isnan(Observation(0.0, 1.0, 1.0).itd)
    assert math.isnan(listener_itd(object()))


def _room(engine: str, rt60: float = 0.58, **acoustics) -> ScenarioBuild:
    data = copy.deepcopy(load_scenario("paper-positioning").data)
    data["environment"]["zones"][0]["rt60"] = rt60
    data["source"]["directivity"] = {"kind": "omni"}
    data["acoustics"].update(acoustics)
    return ScenarioBuild(parse_scenario({**data, "engine": engine, "duration": 4.0}))


def _pose_at(build: ScenarioBuild, distance: float, bearing_deg: float) -> np.ndarray:
    src = np.asarray(build.source.trajectory.position(0.0), dtype=float)
    m = src + distance * np.array([1.0, 0.0])  # in front of the source, on its +x side
    theta = math.atan2(src[1] - m[1], src[0] - m[0]) - math.radians(bearing_deg)
    pose = np.array([m[0] - MICS.offset * math.cos(theta), m[1] - MICS.offset * math.sin(theta),
                     theta])  # fmt: skip
    return Unicycle(build.mics).microphones_xyz(pose)


def test_gcc_phat_on_the_signal_engine_agrees_with_the_geometric_itd_within_a_sample():
    # direct path only (image order 0, no tail): free field
    build = _room("signal", max_order=0, tail=False, snr_db=40.0)
    src = np.array([*build.source.trajectory.position(0.0), build.source.height])
    for distance, bearing in ((1.0, 0.0), (2.0, 35.0), (1.5, -70.0), (2.5, 85.0)):
        mics = _pose_at(build, distance, bearing)
        listener = build.listener(duration=1.0)
        listener.reset(np.random.default_rng(1))
        taus = []
        for k in range(4):
            listener.hear(0.05 * k, mics, src, 0.0)
            taus.append(listener.last_itd())
        truth = geometric_itd(mics, src)
        assert np.all(np.abs(np.array(taus) - truth) < 1.0 / FS), (distance, bearing)


def test_the_energy_engine_itd_leaves_its_energies_as_they_were_and_repeats_with_the_seed():
    build = _room("energy")
    src = np.array([*build.source.trajectory.position(0.0), build.source.height])
    mics = _pose_at(build, 2.0, 40.0)
    a, b = build.listener(), build.listener()
    a.reset(np.random.default_rng(5))
    b.reset(np.random.default_rng(5))
    heard_a, heard_b, itd_a, itd_b = [], [], [], []
    for k in range(20):
        heard_a.append(a.hear(0.05 * k, mics, src, 0.0))
        itd_a.append(a.last_itd())
        heard_b.append(b.hear(0.05 * k, mics, src, 0.0))  # b never asked for its ITD
    engine = build.listener()
    engine.reset(np.random.default_rng(5))
    plain = [tuple(engine.engine.energies(src, 0.0, mics, 0.05 * k)) for k in range(20)]
    assert heard_a == heard_b == [tuple(map(float, p)) for p in plain]
    b.reset(np.random.default_rng(5))
    for k in range(20):
        b.hear(0.05 * k, mics, src, 0.0)
        itd_b.append(b.last_itd())
    assert itd_a == itd_b
    assert all(abs(t) <= 0.31 / SPEED_OF_SOUND for t in itd_a)


def _outlier_rate(taus: list[float], truth: float) -> float:
    return float(np.mean(np.abs(np.array(taus) - truth) > 50e-6))


def test_the_fluctuation_model_follows_the_signal_engine_near_and_far():
    """Near (1 m, RT60 0.58 s) GCC-PHAT has no outliers, in the signal engine as in the
    model; far and to the side (3 m, 80 deg) both give frequent ones, at rates within a
    factor of three of each other."""
    sig_build, en_build = _room("signal"), _room("energy")
    src = np.array([*sig_build.source.trajectory.position(0.0), sig_build.source.height])
    energy = en_build.listener()
    energy.reset(np.random.default_rng(2))
    rates = {}
    for distance, bearing in ((1.0, 30.0), (3.0, 80.0)):
        mics = _pose_at(sig_build, distance, bearing)
        truth = geometric_itd(mics, src)
        signal = sig_build.listener(duration=3.0)
        signal.reset(np.random.default_rng(3))
        sig, mod = [], []
        for k in range(50):
            signal.hear(0.05 * k, mics, src, 0.0)
            sig.append(signal.last_itd())
        for k in range(2000):
            energy.hear(0.05 * k, mics, src, 0.0)
            mod.append(energy.last_itd())
        rates[distance] = (_outlier_rate(sig, truth), _outlier_rate(mod, truth))
    assert rates[1.0][0] < 0.05 and rates[1.0][1] < 0.05
    far_signal, far_model = rates[3.0]
    assert far_signal > 0.1 and far_model > 0.1
    assert 1 / 3 < far_model / far_signal < 3


def test_the_fluctuation_model_checks_its_constants():
    with pytest.raises(ValueError, match="jitter"):
        ITDFluctuation(jitter=0.0)
    model = ITDFluctuation()
    assert model.outlier_probability(0.0, 1.0) == 1.0
    assert model.outlier_probability(1e6, 1.0) < 1e-6
    assert model.outlier_probability(0.1, 0.0) == 0.0  # straight ahead: none
