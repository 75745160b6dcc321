"""Robot and microphone geometry, in REP-103 and in the paper's microphone frame F_m.

World and body frames follow REP-103: x forward, y left, z up, theta counter-clockwise.
The paper's microphone frame F_m (Fig. 1) has y_M forward and x_M along the baseline
towards M1, which is the *right* microphone (x_M points to the robot's right).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .checks import finite, integer
from .paper import OFFSET, SPACING

__all__ = ["MicPair", "Pose", "mic_midpoint", "mic_positions", "source_in_mic_frame", "bearing"]


@dataclass(frozen=True)
class MicPair:
    """Two microphones on a unicycle robot.

    Parameters
    ----------
    spacing:
        d, the distance between the microphones in metres (> 0).
    offset:
        D_x, the signed distance from the wheel axis R to the microphone midpoint M along
        the forward axis, in metres. Positive means M is ahead of the wheel axis.
    left_channel:
        Audio channel (0 or 1) that carries the left microphone; the other is the right one.
    height:
        Height of the microphones above the floor, in metres (used by the simulators).
    """

    spacing: float = SPACING
    offset: float = OFFSET
    left_channel: int = 0
    height: float = 0.4

    def __post_init__(self) -> None:
        spacing = finite("spacing", self.spacing)
        if spacing <= 0:
            raise ValueError(f"spacing must be > 0 m, got {spacing}")
        object.__setattr__(self, "spacing", spacing)
        object.__setattr__(self, "offset", finite("offset", self.offset))
        object.__setattr__(self, "height", finite("height", self.height))
        left = integer("left_channel", self.left_channel)
        if left not in (0, 1):
            raise ValueError(f"left_channel must be 0 or 1, got {self.left_channel!r}")
        object.__setattr__(self, "left_channel", left)

    @property
    def right_channel(self) -> int:
        return 1 - self.left_channel


@dataclass(frozen=True)
class Pose:
    """Planar robot pose in the world: position of the wheel-axis centre and heading."""

    x: float
    y: float
    theta: float

    def __post_init__(self) -> None:
        for name in ("x", "y", "theta"):
            object.__setattr__(self, name, finite(name, getattr(self, name)))

    def as_array(self) -> np.ndarray:
        return np.array([self.x, self.y, self.theta])


def _pose_tuple(pose: Pose | np.ndarray | tuple) -> tuple[float, float, float]:
    if isinstance(pose, Pose):
        return pose.x, pose.y, pose.theta
    x, y, theta = (float(v) for v in pose)
    return x, y, theta


def mic_midpoint(pose: Pose | np.ndarray | tuple, mics: MicPair) -> np.ndarray:
    """World position (x, y) of the microphone midpoint M."""
    x, y, theta = _pose_tuple(pose)
    return np.array([x + mics.offset * math.cos(theta), y + mics.offset * math.sin(theta)])


def mic_positions(pose: Pose | np.ndarray | tuple, mics: MicPair) -> tuple[np.ndarray, np.ndarray]:
    """World positions (x, y) of the left and right microphones."""
    x, y, theta = _pose_tuple(pose)
    m = mic_midpoint((x, y, theta), mics)
    half_left = 0.5 * mics.spacing * np.array([-math.sin(theta), math.cos(theta)])
    return m + half_left, m - half_left


def source_in_mic_frame(
    pose: Pose | np.ndarray | tuple, source_xy: np.ndarray | tuple, mics: MicPair
) -> tuple[float, float]:
    """Source coordinates (x_s, y_s) in F_m: x_s towards the right microphone M1, y_s forward."""
    x, y, theta = _pose_tuple(pose)
    mx = x + mics.offset * math.cos(theta)
    my = y + mics.offset * math.sin(theta)
    dx, dy = float(source_xy[0]) - mx, float(source_xy[1]) - my
    c, s = math.cos(theta), math.sin(theta)
    return dx * s - dy * c, dx * c + dy * s


def bearing(pose: Pose | np.ndarray | tuple, source_xy: np.ndarray | tuple, mics: MicPair) -> float:
    """Bearing of the source seen from M, in radians, counter-clockwise from forward (REP-103)."""
    x_s, y_s = source_in_mic_frame(pose, source_xy, mics)
    return math.atan2(-x_s, y_s)
