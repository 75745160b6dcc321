"""The simulated world: a unicycle robot with two microphones in an acoustic scene, reset
and stepped from outside (see :mod:`auralservo.loop`).

Each :meth:`SimulatedWorld.step` moves the robot exactly along the arc of the command for
one control period, checks the walls, and hears the next window at the new pose.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from ..core.geometry import MicPair, Pose
from ..core.law import Command
from ..loop import GroundTruth, Observation, Transition
from ..rng import RngLike, as_rng
from .listeners import Listener, listener_itd
from .robot import Unicycle
from .trajectories import Trajectory

__all__ = ["SimulatedWorld"]

_NAN = float("nan")


class SimulatedWorld:
    """A robot, a source and what the robot hears, for ``duration`` seconds at period ``dt``.

    Parameters
    ----------
    listener:
        What the robot hears (free field, the energy engine or the signal engine).
    source:
        The source's trajectory (position and facing over time).
    start:
        The robot's pose at reset: (x, y, theta) of the wheel-axis centre.
    mics:
        The microphone pair the robot carries.
    duration, dt:
        Episode length and control period, in seconds; the episode is truncated after
        ``round(duration / dt)`` steps.
    source_height:
        Height of the source, in metres.
    inside:
        ``inside(pose)`` is False once the robot touches a wall; the episode then
        terminates with reason ``"collision"``. None: no walls.

    The world owns no randomness of its own: :meth:`reset` seeds the listener (SPEC 7),
    so the same seed gives the same episode.
    """

    def __init__(
        self,
        listener: Listener,
        source: Trajectory,
        start: Pose | tuple[float, float, float],
        mics: MicPair,
        *,
        duration: float,
        dt: float = 0.05,
        source_height: float = 0.4,
        inside: Callable[[np.ndarray], bool] | None = None,
    ) -> None:
        if not (math.isfinite(duration) and duration > 0):
            raise ValueError(f"duration must be finite and > 0, got {duration}")
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be finite and > 0, got {dt}")
        self._n = int(round(duration / dt))
        if self._n < 1:
            raise ValueError(f"duration ({duration} s) must cover at least one step of dt = {dt} s")
        start_pose = start if isinstance(start, Pose) else Pose(*start)
        self._start = start_pose.as_array()
        if inside is not None and not inside(self._start):
            raise ValueError(f"start pose {tuple(self._start)} is not inside the workspace (walls)")
        self.listener = listener
        self.source = source
        self.mics = mics
        self.robot = Unicycle(mics)
        self.source_height = float(source_height)
        self.inside = inside
        self._dt = float(dt)
        self._pose: np.ndarray | None = None
        self._k = 0

    @property
    def dt(self) -> float:
        return self._dt

    @property
    def steps(self) -> int:
        """Control steps in one episode."""
        return self._n

    @property
    def pose(self) -> np.ndarray:
        """The robot's current pose (a copy)."""
        if self._pose is None:
            raise RuntimeError("call reset() first")
        return self._pose.copy()

    @property
    def time(self) -> float:
        return self._k * self._dt

    def reset(self, seed: RngLike = None) -> Observation:
        """Put the robot at its start pose and hear the first window."""
        self.listener.reset(as_rng(seed))
        self._pose = self._start.copy()
        self._k = 0
        return self._observe()

    def step(self, command: Command | tuple[float, float]) -> Transition:
        """Apply (u, omega) for one period; terminated on a wall hit, truncated at the end."""
        if self._pose is None:
            raise RuntimeError("call reset() before step()")
        u, omega = command[0], command[1]
        if not (math.isfinite(u) and math.isfinite(omega)):
            raise ValueError(f"command must be finite, got ({u}, {omega})")
        self._pose = self.robot.integrate(self._pose, command, self._dt)
        self._k += 1
        if self.inside is not None and not self.inside(self._pose):
            # A pose in a wall is not heard: the energies are NaN.
            return Transition(self._observe(hear=False), terminated=True, reason="collision")
        observation = self._observe()
        if self._k >= self._n:
            return Transition(observation, truncated=True, reason="timeout")
        return Transition(observation)

    def _observe(self, hear: bool = True) -> Observation:
        # The pose array is never changed in place (integrate returns a new one), so the
        # observation can hold it without a copy.
        t = self._k * self._dt
        xy = self.source.position(t)
        src = np.array([xy[0], xy[1], self.source_height], dtype=float)
        pose = self._pose
        truth = GroundTruth(pose, src[:2])
        if not hear:
            return Observation(t, _NAN, _NAN, truth)
        e_left, e_right = self.listener.hear(
            t, self.robot.microphones_xyz(pose), src, float(self.source.heading(t))
        )
        return Observation(t, float(e_left), float(e_right), truth, listener_itd(self.listener))
