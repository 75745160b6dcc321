"""The polar-coordinates go-to-pose controller of Astolfi (1999) for the unicycle.

In the goal's frame, the robot is at distance r from the goal, the goal's direction makes
angle alpha with the robot's heading, and beta = -theta - alpha (Siegwart, Nourbakhsh and
Scaramuzza, Introduction to Autonomous Mobile Robots, Sec. 3.6.2). The law

    u = k_r r,   omega = k_alpha alpha + k_beta beta

is locally exponentially stable for k_r > 0, k_beta < 0, k_alpha - k_r > 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .doa import wrap

__all__ = ["AstolfiGains", "astolfi_command"]

#: Closer than this (m), the goal's direction is numerical noise.
_AT_GOAL = 1e-3


@dataclass(frozen=True)
class AstolfiGains:
    """k_r, k_alpha, k_beta of the law; checked against the stability condition."""

    k_r: float = 0.5
    k_alpha: float = 1.5
    k_beta: float = -0.3

    def __post_init__(self) -> None:
        if not (self.k_r > 0 and self.k_beta < 0 and self.k_alpha - self.k_r > 0):
            raise ValueError(
                "gains must satisfy k_r > 0, k_beta < 0, k_alpha > k_r (Astolfi 1999), got "
                f"k_r={self.k_r}, k_alpha={self.k_alpha}, k_beta={self.k_beta}"
            )


def astolfi_command(
    pose: tuple[float, float, float],
    goal: tuple[float, float, float],
    gains: AstolfiGains,
    reverse_within: float = 0.0,
    turn_first: float = math.pi / 2,
) -> tuple[float, float]:
    """(u, omega) driving ``pose`` (x, y, theta) to ``goal`` (x, y, theta).

    With the goal more than 90 degrees off the heading, the robot reverses when the goal is
    within ``reverse_within`` metres (Astolfi's law in the backward frame: heading and goal
    heading both turned by pi, u negated). Otherwise, with the goal more than
    ``turn_first`` off the heading, it turns in place towards it (u = 0).
    """
    dx, dy = goal[0] - pose[0], goal[1] - pose[1]
    r = math.hypot(dx, dy)
    if r < _AT_GOAL:  # alpha is undefined on the goal: only turn to the goal's heading
        return 0.0, gains.k_alpha * wrap(goal[2] - pose[2])
    alpha = wrap(math.atan2(dy, dx) - pose[2])
    sign = 1.0
    if abs(alpha) > math.pi / 2 and r < reverse_within:
        alpha, sign = wrap(alpha + math.pi), -1.0
    elif abs(alpha) > turn_first:  # turn towards the goal first
        return 0.0, gains.k_alpha * alpha
    beta = wrap(goal[2] - pose[2] - alpha)  # -theta - alpha, theta in the goal's frame
    return sign * gains.k_r * r, gains.k_alpha * alpha + gains.k_beta * beta
