"""A unicycle robot (Sec. II-A): pose integration under (u, omega) commands."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..core.geometry import MicPair
from ..core.law import Command

__all__ = ["Unicycle"]


@dataclass(frozen=True)
class Unicycle:
    """Non-holonomic unicycle carrying a microphone pair.

    ``integrate`` moves the wheel-axis centre exactly along the arc given by a constant
    (u, omega) over dt, so the simulated kinematics match J_r without discretisation error.
    """

    mics: MicPair = MicPair()

    def integrate(
        self, pose: np.ndarray, command: Command | tuple[float, float], dt: float
    ) -> np.ndarray:
        x, y, theta = (float(v) for v in pose)
        u, omega = float(command[0]), float(command[1])
        if abs(omega) < 1e-9:
            # Second-order expansion of the arc; exact in the limit omega -> 0.
            mid = theta + 0.5 * omega * dt
            x += u * dt * math.cos(mid)
            y += u * dt * math.sin(mid)
        else:
            r = u / omega
            x += r * (math.sin(theta + omega * dt) - math.sin(theta))
            y -= r * (math.cos(theta + omega * dt) - math.cos(theta))
        theta = math.atan2(math.sin(theta + omega * dt), math.cos(theta + omega * dt))
        return np.array([x, y, theta])

    def microphones_xyz(self, pose: np.ndarray) -> np.ndarray:
        """World positions of the (left, right) microphones, shape (2, 3), at ``mics.height``.

        The same geometry as :func:`~auralservo.geometry.mic_positions`, on plain floats:
        the simulator calls it at every step.
        """
        x, y, theta = float(pose[0]), float(pose[1]), float(pose[2])
        c, s = math.cos(theta), math.sin(theta)
        m = self.mics
        mx, my = x + m.offset * c, y + m.offset * s
        hx, hy = -0.5 * m.spacing * s, 0.5 * m.spacing * c  # half baseline, to the left
        return np.array([[mx + hx, my + hy, m.height], [mx - hx, my - hy, m.height]])
