"""Closed-loop behaviour of the servo in the free-field simulator."""

import math

import numpy as np
import pytest

import auralservo as asv
from auralservo.simulation.driver import simulate, teach_pose, teach_servo
from auralservo.simulation.listeners import FreeFieldListener
from auralservo.simulation.robot import Unicycle
from auralservo.simulation.trajectories import Static, Waypoints
from conftest import pose_seeing_source

SOURCE = Static((0.0, 0.0))
GRID = [
    (distance, bearing_deg)
    for distance in (1.0, 1.5, 2.0)
    for bearing_deg in (22.5, 67.5, 112.5, 157.5, -22.5, -67.5, -112.5, -157.5)
]


def taught_servo(mics, task="ild+energy", **kw):
    servo = asv.Servo(mics, task=task, **kw)
    teach_servo(servo, FreeFieldListener(), SOURCE, 0.8)
    return servo


def test_teach_pose_puts_midpoint_in_front_facing_the_source(mics):
    pose = teach_pose(np.array([1.0, 2.0]), math.pi / 2, 0.8, mics)
    m = asv.mic_midpoint(pose, mics)
    assert np.allclose(m, [1.0, 2.8])
    assert asv.bearing(pose, (1.0, 2.0), mics) == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize(("distance", "bearing_deg"), GRID)
def test_combined_task_converges_from_grid_of_start_poses(mics, distance, bearing_deg):
    servo = taught_servo(mics)
    start = pose_seeing_source((0.0, 0.0), distance, math.radians(bearing_deg), mics)
    result = simulate(servo, FreeFieldListener(), SOURCE, start, duration=90.0,
                      desired_distance=0.8)  # fmt: skip
    assert abs(result.final_distance - 0.8) <= 0.05 * 0.8, result.summary()
    assert abs(result.final_bearing_deg) <= 3.0, result.summary()
    assert result.converged()


def test_grid_includes_sources_behind_the_robot(mics):
    behind = [b for _, b in GRID if abs(b) > 90]
    assert len(GRID) >= 24 and len(behind) >= 6


def test_source_behind_first_drives_away_then_recovers(mics):
    """Paper Sec. III-D: with y_s < 0 the error first grows, until y_s > 0."""
    servo = taught_servo(mics)
    start = pose_seeing_source((0.0, 0.0), 2.0, math.radians(157.5), mics)
    result = simulate(servo, FreeFieldListener(), SOURCE, start, duration=90.0,
                      desired_distance=0.8)  # fmt: skip
    assert result.distance.max() > 2.0 + 1.0  # it drove away first
    assert result.converged()


def test_source_dead_behind_is_not_recovered_without_disambiguation(mics):
    """rho = 1 exactly behind: x-hat = 0, no rotation, and the robot flees. A known limit."""
    servo = taught_servo(mics)
    start = pose_seeing_source((0.0, 0.0), 2.0, math.pi, mics)
    result = simulate(servo, FreeFieldListener(), SOURCE, start, duration=20.0,
                      desired_distance=0.8)  # fmt: skip
    assert result.final_distance > 5.0
    assert not result.converged()


@pytest.mark.parametrize("bearing_deg", [-150.0, -100.0, -45.0, 10.0, 60.0, 120.0])
def test_ild_task_turns_the_robot_to_face_the_source(mics, bearing_deg):
    servo = asv.Servo(mics, task="ild")
    servo.set_desired(rho=1.0)
    start = pose_seeing_source((0.0, 0.0), 2.0, math.radians(bearing_deg), mics)
    result = simulate(servo, FreeFieldListener(), SOURCE, start, duration=30.0)
    assert abs(result.final_bearing_deg) < 1.0
    assert np.all(result.u == 0.0)  # rotation only


def test_ild_pinv_task_moves_and_faces_the_source(mics):
    servo = asv.Servo(mics, task="ild-pinv")
    servo.set_desired(rho=1.0)
    start = pose_seeing_source((0.0, 0.0), 2.0, math.radians(60.0), mics)
    result = simulate(servo, FreeFieldListener(), SOURCE, start, duration=40.0)
    assert abs(result.final_bearing_deg) < 2.0
    assert np.any(result.u != 0.0)


def test_energy_task_reaches_the_desired_distance(mics):
    servo = taught_servo(mics, task="energy")
    start = pose_seeing_source((0.0, 0.0), 2.5, 0.0, mics)
    result = simulate(servo, FreeFieldListener(), SOURCE, start, duration=40.0,
                      desired_distance=0.8)  # fmt: skip
    assert result.final_distance == pytest.approx(0.8, rel=0.01)
    assert np.all(result.omega == 0.0)


def test_moving_source_is_followed(mics):
    servo = taught_servo(mics)
    path = Waypoints([(0, 0), (4, 0), (4, 3), (0, 3)], speed=0.15, loop=True)
    start = asv.Pose(-1.5, 0.3, 0.2)  # behind the source, which drives off along +x
    result = simulate(servo, FreeFieldListener(), path, start, duration=80.0,
                      desired_distance=0.8)  # fmt: skip
    late = result.t > 15.0
    assert result.source[-1] @ result.source[-1] > 0  # the source did move
    assert np.abs(result.distance[late] - 0.8).max() < 0.6
    assert np.abs(result.bearing_deg[late]).mean() < 10.0


def test_following_lags_more_when_the_source_is_faster(mics):
    """The adaptive gain lowers lambda for large errors: a price in lag (DESIGN.md)."""
    lags = []
    for speed in (0.1, 0.3):
        servo = taught_servo(mics)
        path = Waypoints([(0, 0), (8, 0)], speed=speed)
        start = pose_seeing_source((0.0, 0.0), 0.8, 0.0, mics)
        r = simulate(servo, FreeFieldListener(), path, start, duration=20.0)
        lags.append(np.mean(r.distance[r.t > 8.0]))
    assert lags[1] > lags[0] + 0.1


@pytest.mark.parametrize(("bearing_deg", "sign"), [(40.0, 1.0), (120.0, 1.0), (-40.0, -1.0),
                                                   (-120.0, -1.0)])  # fmt: skip
def test_first_command_turns_towards_the_louder_side(mics, bearing_deg, sign):
    servo = taught_servo(mics)
    pose = pose_seeing_source((0.0, 0.0), 2.0, math.radians(bearing_deg), mics)
    mics_xyz = Unicycle(mics).microphones_xyz(pose.as_array())
    e_left, e_right = FreeFieldListener().expected(mics_xyz, np.array([0, 0, 0.4]), 0.0)
    assert (e_left > e_right) == (sign > 0)
    omega = servo.command(left=e_left, right=e_right).omega
    assert np.sign(omega) == sign


def test_noisy_energies_still_converge_and_same_seed_same_run(mics):
    listener = FreeFieldListener(dof=400.0)  # window-energy CV of 7 %
    start = pose_seeing_source((0.0, 0.0), 1.5, math.radians(50.0), mics)
    runs = []
    for seed in (7, 7, 8):
        servo = taught_servo(mics)
        runs.append(simulate(servo, listener, SOURCE, start, duration=40.0, rng=seed,
                             desired_distance=0.8))  # fmt: skip
    assert np.array_equal(runs[0].pose, runs[1].pose)
    assert not np.array_equal(runs[0].pose, runs[2].pose)
    for r in runs:
        assert abs(np.median(r.distance[-100:]) - 0.8) < 0.08
        assert abs(np.median(r.bearing_deg[-100:])) < 5.0


def test_no_signal_stops_the_robot(mics):
    class Silent:
        def reset(self, rng):
            pass

        def hear(self, t, mics_xyz, source_xyz, facing):
            return 0.0, 0.0

    servo = taught_servo(mics)
    result = simulate(servo, Silent(), SOURCE, (2.0, 0.0, 0.0), duration=1.0)
    assert np.all(result.u == 0) and np.all(result.omega == 0)
    assert set(result.status) == {"no_signal"}
