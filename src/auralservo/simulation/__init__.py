"""Simulation: the unicycle robot, source trajectories, listeners, the steppable world,
the driver loop and the results of runs."""

from .driver import simulate, teach_pose, teach_servo
from .listeners import EnergyListener, FreeFieldListener, Listener, SignalListener
from .results import Outcome, RunList, RunResult
from .robot import Unicycle
from .trajectories import Static, Waypoints, make_trajectory
from .world import SimulatedWorld

__all__ = [
    "EnergyListener",
    "FreeFieldListener",
    "Listener",
    "Outcome",
    "RunList",
    "RunResult",
    "SignalListener",
    "SimulatedWorld",
    "Static",
    "Unicycle",
    "Waypoints",
    "make_trajectory",
    "simulate",
    "teach_pose",
    "teach_servo",
]
