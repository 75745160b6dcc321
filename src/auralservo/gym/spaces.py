"""What the learning environments observe and how they score a step (shared by the single
and the vector environment).

Observation (float32), in this order:

- ``ln rho`` = ln(E_right / E_left), clipped to +-30 (the paper's ILD, eq. 10, in log);
- ``E / E*``, the mean energy (eq. 30) over its value at the desired pose, clipped to 1e6;
- optionally the raw energies ``(E_left, E_right)`` (``include_energies``), up to 1e30;
- optionally the last command ``(u, omega)`` (``include_command``).

After a wall hit nothing is heard: the last heard features are repeated.

Reward of a step, with d the distance from the microphone midpoint to the source, d* the
teaching distance and b the source's bearing (rad, 0 straight ahead)::

    cost = |d - d*| / d* + bearing_weight * |b| / pi
    r = -dt * cost - [wall hit] * (wall_penalty + T_left * cost)

so an episode's return is minus the time-integrated relative distance error and bearing
error. A wall hit ends the episode, so it also pays the cost of its pose for the time
``T_left`` that was left (crashing early is never cheaper than staying put), plus
``wall_penalty`` (default 10, about the cost of staying 1 m off for 10 s at d* = 1 m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from gymnasium import spaces

__all__ = ["ObservationConfig", "RewardConfig", "observation_space", "action_space",
           "observe", "reward"]  # fmt: skip

LN_RHO_MAX = 30.0
ENERGY_RATIO_MAX = 1e6
#: Raw energies (arbitrary units) are clipped to this.
ENERGY_MAX = 1e30


@dataclass(frozen=True)
class ObservationConfig:
    include_energies: bool = False
    include_command: bool = False

    @property
    def size(self) -> int:
        return 2 + 2 * self.include_energies + 2 * self.include_command


@dataclass(frozen=True)
class RewardConfig:
    bearing_weight: float = 0.5
    wall_penalty: float = 10.0

    def __post_init__(self) -> None:
        for name in ("bearing_weight", "wall_penalty"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {v!r}")


def observation_space(cfg: ObservationConfig, limits: tuple[float, float]) -> spaces.Box:
    lo = [-LN_RHO_MAX, 0.0]
    hi = [LN_RHO_MAX, ENERGY_RATIO_MAX]
    if cfg.include_energies:
        lo += [0.0, 0.0]
        hi += [ENERGY_MAX, ENERGY_MAX]
    if cfg.include_command:
        lo += [-limits[0], -limits[1]]
        hi += [limits[0], limits[1]]
    return spaces.Box(np.array(lo, np.float32), np.array(hi, np.float32), dtype=np.float32)


def action_space(limits: tuple[float, float]) -> spaces.Box:
    """(u, omega) in m/s and rad/s, within the servo's limits."""
    lim = np.array(limits, dtype=np.float32)
    return spaces.Box(-lim, lim, dtype=np.float32)


def observe(
    cfg: ObservationConfig,
    energies: np.ndarray,
    desired_energy: np.ndarray,
    command: np.ndarray,
    last: np.ndarray | None,
) -> np.ndarray:
    """(n, size) observations for (n, 2) energies; rows with NaN energies repeat ``last``."""
    e = np.asarray(energies, dtype=np.float64)
    left, right = e[:, 0], e[:, 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        ln_rho = np.clip(np.log(right) - np.log(left), -LN_RHO_MAX, LN_RHO_MAX)
        ratio = np.clip((0.5 * left + 0.5 * right) / desired_energy, 0.0, ENERGY_RATIO_MAX)
    cols = [ln_rho, ratio]
    if cfg.include_energies:
        cols += [np.clip(left, 0.0, ENERGY_MAX), np.clip(right, 0.0, ENERGY_MAX)]
    if cfg.include_command:
        cols += [command[:, 0], command[:, 1]]
    obs = np.column_stack(cols).astype(np.float32)
    heard = np.isfinite(e).all(axis=1)
    if last is not None and not heard.all():
        obs[~heard] = last[~heard]
    return obs


def reward(
    cfg: RewardConfig,
    distance: np.ndarray,
    bearing: np.ndarray,
    collided: np.ndarray,
    desired_distance: float,
    dt: float,
    time_left: np.ndarray | float,
) -> np.ndarray:
    """The reward of the module doc, per robot; ``time_left`` (s) is T_left."""
    cost = np.abs(distance - desired_distance) / desired_distance
    cost = cost + cfg.bearing_weight * np.abs(bearing) / math.pi
    hit = np.asarray(collided, dtype=np.float64)
    return -dt * cost - hit * (cfg.wall_penalty + np.maximum(time_left, 0.0) * cost)
