"""Odometry received from the robot, kept for the logs (ROS-agnostic: plain numbers).

The ROS 2 output pushes every ``nav_msgs/msg/Odometry`` it receives into an
:class:`OdometryBuffer`; the CSV log writes the latest pose and twist beside each command,
the MCAP log writes every message received since its last write.
"""

from __future__ import annotations

import math
import threading
from collections import deque
from typing import NamedTuple

__all__ = ["OdometrySample", "OdometryBuffer", "ODOM_COLUMNS"]

#: The CSV columns of the latest odometry (NaN before any has arrived).
ODOM_COLUMNS = ("odom_stamp", "odom_x", "odom_y", "odom_yaw", "odom_v", "odom_omega")


class OdometrySample(NamedTuple):
    """One ``nav_msgs/msg/Odometry`` message, as plain numbers."""

    sec: int
    nanosec: int
    frame_id: str
    child_frame_id: str
    position: tuple[float, float, float]
    orientation: tuple[float, float, float, float]  # x, y, z, w
    linear: tuple[float, float, float]
    angular: tuple[float, float, float]
    pose_covariance: tuple[float, ...] = (0.0,) * 36
    twist_covariance: tuple[float, ...] = (0.0,) * 36

    @property
    def stamp(self) -> float:
        return self.sec + 1e-9 * self.nanosec

    @property
    def yaw(self) -> float:
        x, y, z, w = self.orientation
        return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))

    def columns(self) -> tuple[float, ...]:
        """Values of :data:`ODOM_COLUMNS`: stamp, x, y, yaw, linear.x, angular.z."""
        return (self.stamp, self.position[0], self.position[1], self.yaw, self.linear[0],
                self.angular[2])  # fmt: skip


_NO_ODOM = (math.nan,) * len(ODOM_COLUMNS)


class OdometryBuffer:
    """The latest odometry, and the last ``maxlen`` messages numbered in arrival order.

    Written by the ROS executor's thread, read by the loop's thread.
    """

    def __init__(self, maxlen: int = 256) -> None:
        self._lock = threading.Lock()
        self._recent: deque[tuple[int, OdometrySample]] = deque(maxlen=maxlen)
        self.count = 0

    def push(self, sample: OdometrySample) -> None:
        with self._lock:
            self.count += 1
            self._recent.append((self.count, sample))

    def latest(self) -> OdometrySample | None:
        with self._lock:
            return self._recent[-1][1] if self._recent else None

    def latest_columns(self) -> tuple[float, ...]:
        """:data:`ODOM_COLUMNS` of the latest message, NaN before any."""
        last = self.latest()
        return _NO_ODOM if last is None else last.columns()

    def since(self, seen: int) -> tuple[list[OdometrySample], int]:
        """Messages numbered above ``seen`` (those still kept), and the newest number."""
        with self._lock:
            new = [s for k, s in self._recent if k > seen]
            return new, self.count
