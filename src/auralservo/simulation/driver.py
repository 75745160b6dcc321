"""Closed-loop simulation: a unicycle robot with two microphones servoing on what it hears."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from ..core.geometry import MicPair, Pose
from ..core.servo import Servo
from ..loop import StepCallback, drive
from ..rng import as_rng
from .listeners import Listener
from .results import RunResult
from .robot import Unicycle
from .trajectories import Trajectory
from .world import SimulatedWorld

__all__ = ["simulate", "teach_pose", "teach_servo"]

def _source_xyz(source: Trajectory, t: float, height: float) -> tuple[np.ndarray, float]:
    xy = np.asarray(source.position(t), dtype=float)
    return np.array([xy[0], xy[1], height]), float(source.heading(t))


def teach_pose(source_xy: np.ndarray, facing: float, distance: float, mics: MicPair) -> Pose:
    """The pose with the microphone midpoint ``distance`` in front of the source, facing it.

    "In front" is along the source's facing direction, as when the paper learns E* with the
    robot 80 cm in front of the loudspeaker (Sec. VI-B).
    """
    mx = float(source_xy[0]) + distance * math.cos(facing)
    my = float(source_xy[1]) + distance * math.sin(facing)
    theta = math.atan2(math.sin(facing + math.pi), math.cos(facing + math.pi))
    return Pose(mx - mics.offset * math.cos(theta), my - mics.offset * math.sin(theta), theta)


def teach_servo(
    servo: Servo,
    listener: Listener,
    source: Trajectory,
    distance: float,
    *,
    source_height: float = 0.4,
    windows: int = 10,
    rho: float | None = 1.0,
    rng: np.random.Generator | int | None = None,
) -> Pose:
    """Teach ``servo`` its desired features at ``distance`` in front of the source at t = 0.

    The energies are averaged over ``windows`` windows. rho* is set to ``rho`` (the paper's
    1), or learned too when ``rho`` is None. Returns the teaching pose.
    """
    if windows < 1:
        raise ValueError(f"windows must be >= 1, got {windows}")
    listener.reset(as_rng(rng))
    src, facing = _source_xyz(source, 0.0, source_height)
    pose = teach_pose(src[:2], facing, distance, servo.mics)
    mics_xyz = Unicycle(servo.mics).microphones_xyz(pose.as_array())
    heard = np.array([listener.hear(0.0, mics_xyz, src, facing) for _ in range(windows)])
    left, right = heard.mean(axis=0)
    servo.teach(left=float(left), right=float(right), rho=rho)
    return pose


def simulate(
    servo: Servo,
    listener: Listener,
    source: Trajectory,
    start: Pose | tuple[float, float, float],
    *,
    duration: float = 30.0,
    dt: float = 0.05,
    source_height: float = 0.4,
    desired_distance: float | None = None,
    rng: np.random.Generator | int | None = None,
    on_step: StepCallback | None = None,
    inside: Callable[[np.ndarray], bool] | None = None,
    metadata: dict | None = None,
) -> RunResult:
    """Run the servo in closed loop for ``duration`` seconds at control period ``dt``.

    A :class:`~auralservo.simulation.world.SimulatedWorld` driven by
    :func:`~auralservo.loop.drive`: at each step the robot hears a window at its current
    pose, the servo computes a command, and the robot moves under it for ``dt``.
    ``on_step(observation, step)`` is called as each step completes (a logger can write
    and flush there).

    ``inside(pose)`` bounds the workspace: when it turns False (the robot would hit a wall)
    the run stops there, its outcome is a collision, and ``metadata["collision_time"]``
    records when.
    """
    world = SimulatedWorld(listener, source, start, servo.mics, duration=duration, dt=dt,
                           source_height=source_height, inside=inside)  # fmt: skip
    return drive(servo, world, seed=rng, on_step=on_step, desired_distance=desired_distance,
                 metadata=metadata)  # fmt: skip
