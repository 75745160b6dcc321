"""The closed loop, stepped from outside: what a world observes, and the driver of servo and world.

A *world* is anything the servo closes its loop through: the simulated robot in its
acoustic scene, a live robot with a sound card, a learning environment. It is reset and
stepped, in the manner of Gymnasium:

- ``reset(seed) -> Observation``: the first window heard;
- ``step(command) -> Transition``: apply (u, omega) for one control period and hear the
  next window; the transition says whether the episode is over (``terminated`` by an event
  such as a wall hit, ``truncated`` when the duration is over).

:func:`drive` is the loop itself: observe, compute the law, act, until the world says stop.
Every run (simulated or live) goes through it and returns a
:class:`~auralservo.simulation.results.RunResult` with every step's diagnostics.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, NamedTuple, Protocol

import numpy as np

from .core.law import Command
from .core.servo import Servo, ServoStatus, ServoStep

if TYPE_CHECKING:
    from .simulation.results import RunResult

__all__ = ["GroundTruth", "Observation", "Transition", "World", "Controller", "StepCallback",
           "drive"]  # fmt: skip


class GroundTruth(NamedTuple):
    """What a simulator knows and a robot does not: the robot's pose and the source."""

    pose: np.ndarray  # (x, y, theta) of the wheel-axis centre, world frame (REP-103)
    source: np.ndarray  # (x, y) of the source, world frame


class Observation(NamedTuple):
    """One window heard: its time, the energies of the left and right microphones, its ITD.

    ``truth`` is the ground truth at that time, for logging and scoring; None on a real
    robot. A world that cannot hear (a pose inside a wall, a device gone) reports NaN
    energies; the driver never passes those to the servo. ``itd`` is the window's
    interaural time difference in seconds (the left microphone's delay behind the right
    one), NaN when the world does not measure it.
    """

    t: float
    left: float
    right: float
    truth: GroundTruth | None = None
    itd: float = math.nan


class Transition(NamedTuple):
    """The outcome of one :meth:`World.step`."""

    observation: Observation
    terminated: bool = False  # ended by an event: a wall hit, a device that is gone
    truncated: bool = False  # the duration is over
    reason: str = ""  # why it ended: "collision", "timeout", ...


class World(Protocol):
    """What the servo's loop is closed through (see the module docstring)."""

    @property
    def dt(self) -> float: ...

    def reset(self, seed: np.random.Generator | np.random.SeedSequence | int | None = None
              ) -> Observation: ...  # fmt: skip

    def step(self, command: Command) -> Transition: ...


class Controller(Protocol):
    """What :func:`drive` closes the loop with: a :class:`Servo`, or any controller (such as
    a localize-then-move baseline) that answers each window with a :class:`ServoStep`, and
    whose ``task.names`` label the values it reports (and ``mics`` and ``desired``, which
    the run records)."""

    @property
    def task(self) -> Any: ...

    def step(self, left: float, right: float, *, itd: float | None = None) -> ServoStep: ...


#: ``on_step(observation, step)``: called once the servo has answered an observation,
#: before the command is applied. A logger writes and flushes its row here.
StepCallback = Callable[[Observation, ServoStep], None]


def drive(
    servo: Servo | Controller,
    world: World,
    *,
    seed: np.random.Generator | np.random.SeedSequence | int | None = None,
    on_step: StepCallback | None = None,
    max_steps: int | None = None,
    desired_distance: float | None = None,
    metadata: dict | None = None,
    keep_last: int | None = None,
) -> RunResult:
    """Close the loop of ``servo`` through ``world`` until the world ends the episode.

    ``servo`` is a :class:`Servo` or any :class:`Controller`; each step it gets the window's
    energies and its ITD (NaN where the world measures none).

    Each iteration: the servo answers the last observation (eq. 6 / 40), ``on_step`` sees
    both, and the world applies the command for one period. An observation with non-finite
    energies (nothing could be heard) is not passed to the servo: the command is zero,
    with status ``no_signal``. ``max_steps`` bounds the loop for worlds without a duration;
    ``keep_last`` bounds the memory of a long run (a live robot): the result then holds the
    last ``keep_last`` steps, while ``on_step`` still sees every one. Returns the run with
    every kept step's diagnostics.
    """
    from .simulation.results import RunRecorder

    recorder = RunRecorder(servo, desired_distance=desired_distance, metadata=metadata,
                           keep_last=keep_last)  # fmt: skip
    unheard = ServoStep(Command(0.0, 0.0), ServoStatus.NO_SIGNAL, names=servo.task.names)
    observation = world.reset(seed)
    k = 0
    while True:
        left, right = observation.left, observation.right
        if math.isfinite(left) and math.isfinite(right):
            step = servo.step(left=left, right=right, itd=observation.itd)
        else:
            step = unheard
        recorder.record(observation, step)
        if on_step is not None:
            on_step(observation, step)
        k += 1
        transition = world.step(step.command)
        if transition.terminated or transition.truncated:
            recorder.end(transition)
            break
        if max_steps is not None and k >= max_steps:
            recorder.end(transition._replace(truncated=True, reason="max_steps"))
            break
        observation = transition.observation
    return recorder.result()
