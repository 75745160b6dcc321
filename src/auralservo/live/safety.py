"""Safety of the live robot: when to stop, and the limits every published command obeys.

:class:`SafetyMonitor` says why the robot must stop, if it must: the device failed, no
feature update came within the watchdog period, the signal stayed below a floor for longer
than a timeout, or the servo itself reported a stop status. :class:`MotionLimiter` clips
each published command to the velocity limits and to the acceleration limits from the
previous published command, so even a stop ramps down at the deceleration limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..core.checks import positive
from ..core.law import Command
from ..core.servo import ServoStep

__all__ = ["MotionLimits", "MotionLimiter", "SafetyConfig", "SafetyMonitor"]

_ZERO = Command(0.0, 0.0)


@dataclass(frozen=True)
class MotionLimits:
    """Bounds on |u| (m/s), |omega| (rad/s) and their rates of change (m/s^2, rad/s^2)."""

    linear: float = 0.5
    angular: float = 1.0
    linear_accel: float = 1.0
    angular_accel: float = 2.0

    def __post_init__(self) -> None:
        for name in ("linear", "angular", "linear_accel", "angular_accel"):
            object.__setattr__(self, name, positive(name, getattr(self, name)))

    def stop_time(self) -> float:
        """The longest ramp from the velocity limits down to zero, in seconds."""
        return max(self.linear / self.linear_accel, self.angular / self.angular_accel)


def _clip(value: float, low: float, high: float) -> float:
    return low if value < low else high if value > high else value


class MotionLimiter:
    """Velocity and acceleration limits, per axis, from the last published command."""

    def __init__(self, limits: MotionLimits) -> None:
        self.limits = limits
        self.last = _ZERO
        self._t: float | None = None

    def reset(self) -> None:
        self.last = _ZERO
        self._t = None

    def __call__(self, target: Command, now: float) -> Command:
        """The command to publish at ``now`` (s, any monotonic clock) on the way to ``target``."""
        lim = self.limits
        u, w = target
        if not (math.isfinite(u) and math.isfinite(w)):
            u, w = 0.0, 0.0
        u = _clip(u, -lim.linear, lim.linear)
        w = _clip(w, -lim.angular, lim.angular)
        dt = 0.0 if self._t is None else max(now - self._t, 0.0)
        if self._t is None:  # the first command starts from rest, over one nominal period
            dt = 0.05
        du, dw = lim.linear_accel * dt, lim.angular_accel * dt
        u = _clip(u, self.last.u - du, self.last.u + du)
        w = _clip(w, self.last.omega - dw, self.last.omega + dw)
        self.last, self._t = Command(u, w), now
        return self.last


@dataclass(frozen=True)
class SafetyConfig:
    """When the robot stops.

    signal_floor:
        Fraction of the taught E* below which the mean energy counts as no signal.
    signal_timeout:
        Seconds the energy may stay below the floor before the robot stops.
    watchdog:
        Seconds without a feature update before the robot stops.
    """

    signal_floor: float = 0.01
    signal_timeout: float = 0.5
    watchdog: float = 0.25

    def __post_init__(self) -> None:
        for name in ("signal_floor", "signal_timeout", "watchdog"):
            object.__setattr__(self, name, positive(name, getattr(self, name)))


class SafetyMonitor:
    """Tracks the stop conditions; :meth:`reason` is "" while the robot may move."""

    def __init__(self, config: SafetyConfig, desired_energy: float) -> None:
        self.config = config
        self.floor = config.signal_floor * desired_energy
        self.device_error = ""
        self._last_update: float | None = None
        self._quiet_since: float | None = None
        self._servo_stop = ""

    def feature_update(self, now: float, energy: float) -> None:
        """A new energy window arrived at ``now`` with mean energy ``energy``."""
        self._last_update = now
        if energy < self.floor or not math.isfinite(energy):
            if self._quiet_since is None:
                self._quiet_since = now
        else:
            self._quiet_since = None

    def servo_step(self, step: ServoStep) -> None:
        self._servo_stop = step.status.value if step.stopped else ""

    def device_failed(self, reason: str) -> None:
        self.device_error = reason or "device failure"

    def device_ok(self, now: float) -> None:
        self.device_error = ""
        self._last_update = now

    def reason(self, now: float) -> str:
        """Why the robot must stop now, or "" if it may move."""
        if self.device_error:
            return self.device_error
        if self._last_update is None or now - self._last_update > self.config.watchdog:
            return "watchdog: no feature update"
        if self._quiet_since is not None and now - self._quiet_since > self.config.signal_timeout:
            return "signal_lost"
        if self._servo_stop:
            return f"servo: {self._servo_stop}"
        return ""
