"""Feed-forward of the source's motion: the part of de/dt that the robot did not cause.

As visual servoing does for a moving target, the law becomes

    q_dot = -lambda J-hat^-1 e - J-hat^-1 (de/dt)-hat,

where (de/dt)-hat estimates the rate of the error due to the source alone: the measured
de/dt minus J-hat q_dot, the rate the robot's own last command should have caused
(eq. 3 with the approximated J-hat of eq. 41). It is estimated by an alpha-beta filter on
the error with the robot's rate as known input: predict e + (J-hat q_dot + w) dt, then
correct the error by ``alpha`` and the rate w by ``beta / dt`` of the innovation.

When J-hat is wrong (a fixed estimate, Fig. 6), w also absorbs (J - J-hat) q_dot; in
steady state the closed loop then still obeys de/dt = -lambda e, since the filter's
fixed point satisfies J q_dot = -lambda e - (source's rate). The filter's dynamics stay
stable while beta (1 + g) < 2, with g the largest eigenvalue of J J-hat^-1 - I.

:class:`FeedForward` is the immutable configuration (a field of the servo's config);
:class:`FeedForwardState` is the servo's state for it, reset by :meth:`Servo.reset`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .checks import positive

__all__ = ["FeedForward", "FeedForwardState"]


@dataclass(frozen=True)
class FeedForward:
    """Configuration of the feed-forward: control period (s), filter gains, rate bound.

    ``period`` is the time between two servo steps (the scenario's dt). ``alpha`` in
    (0, 1] corrects the error estimate, ``beta`` in (0, 1) the rate estimate; a smaller
    ``beta`` averages the noisy window-to-window differences over more steps (about
    1 / beta). ``max_rate`` bounds |w| per feature (error units per second), so that one
    outlier window cannot throw the robot. Through silences (an activity detector's),
    the servo *coasts* for at most ``coast`` seconds: the filter predicts the error from
    the last motion, e-hat += (J-hat q_dot + w) dt, and the law runs on that prediction
    with the last J-hat and gain, so the robot keeps moving with the source. The rate it
    coasts on is w averaged over the heard windows with time constant ``smooth`` seconds,
    not the last window's w: one window's w carries that window's fluctuation (beta / dt
    of its innovation), which the closed loop corrects at once while the source sounds,
    but which a coast of a whole silence integrates into a distance error.
    """

    period: float = 0.05
    alpha: float = 0.5
    beta: float = 0.05
    max_rate: float = 2.0
    coast: float = 2.0
    smooth: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "period", positive("feed-forward period", self.period))
        object.__setattr__(self, "smooth", positive("feed-forward smooth", self.smooth))
        if isinstance(self.coast, bool) or not isinstance(self.coast, int | float) or not (
            0.0 <= self.coast < math.inf
        ):  # fmt: skip
            raise ValueError(f"feed-forward coast must be finite and >= 0 s, got {self.coast!r}")
        object.__setattr__(self, "coast", float(self.coast))
        object.__setattr__(self, "max_rate", positive("feed-forward max_rate", self.max_rate))
        for name, hi in (("alpha", 1.0), ("beta", 1.0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise TypeError(f"feed-forward {name} must be a number, got {value!r}")
            if not (0.0 < value <= hi) or (name == "beta" and value >= 1.0):
                raise ValueError(f"feed-forward {name} must lie in (0, {hi:g}], got {value!r}")
            object.__setattr__(self, name, float(value))

    def start(self) -> FeedForwardState:
        """A fresh filter state (nothing heard yet)."""
        return FeedForwardState()


@dataclass
class FeedForwardState:
    """The alpha-beta filter's state: filtered error, source rate w, and the rate J-hat q_dot
    that the last command should cause. Compared, copied and pickled as plain data."""

    error: tuple[float, ...] = ()
    rate: tuple[float, ...] = ()
    robot_rate: tuple[float, ...] = ()
    steps: int = 0
    pending: int = 0  # periods since the last update (steps that stopped, silences)
    jacobian: tuple[tuple[float, ...], ...] = ()  # J-hat of the last command
    gain: float = 0.0  # lambda of the last command
    smoothed: tuple[float, ...] = ()  # w averaged over the heard windows (``smooth``)
    silent: bool = False  # the last step was a silent prediction

    def reset(self) -> None:
        self.error, self.rate, self.robot_rate, self.steps, self.pending = (), (), (), 0, 0
        self.jacobian, self.gain, self.smoothed, self.silent = (), 0.0, (), False

    def take(self) -> tuple[float, ...]:
        """The rate the last command should cause, forgotten once taken (a step that stops
        sends no command, so the next prediction counts no robot motion)."""
        rate, self.robot_rate = self.robot_rate, ()
        self.pending += 1
        return rate

    def update(
        self, config: FeedForward, error: tuple[float, ...], robot: tuple[float, ...] = ()
    ) -> tuple[float, ...]:
        """Take the error measured now and the rate J-hat q_dot of the command applied since
        the last update (see :meth:`take`); return w, the source's estimated part of de/dt."""
        n = len(error)
        if len(self.error) != n:  # first window, or after a reset
            self.error, self.rate, self.robot_rate = tuple(error), (0.0,) * n, ()
            self.steps, self.pending = 1, 0
            self.smoothed, self.silent = self.rate, False
            return self.rate
        gap = max(self.pending, 1)
        self.pending = 0
        dt, a, b, cap = config.period * gap, config.alpha, config.beta / gap, config.max_rate
        robot = robot if len(robot) == n else (0.0,) * n
        new_e, new_w = [], []
        for e, e_hat, w, jq in zip(error, self.error, self.rate, robot):
            predicted = e_hat + (jq + w) * dt
            r = e - predicted
            w = min(cap, max(-cap, w + b * r / dt))
            e_hat = predicted + a * r
            if not (math.isfinite(w) and math.isfinite(e_hat)):
                e_hat, w = e, 0.0
            new_e.append(e_hat)
            new_w.append(w)
        self.error, self.rate = tuple(new_e), tuple(new_w)
        self.steps += 1
        k = dt / config.smooth
        if len(self.smoothed) != n:
            self.smoothed = self.rate
        else:
            self.smoothed = tuple(s + min(k, 1.0) * (w - s)
                                  for s, w in zip(self.smoothed, self.rate))  # fmt: skip
        self.silent = False
        return self.rate

    def commanded(
        self, jacobian: tuple[tuple[float, ...], ...], q: tuple[float, ...], gain: float
    ) -> None:
        """Record the command sent, as the error rate J-hat q it should cause next period,
        with the J-hat and the gain it was computed with."""
        rate = tuple(sum(j * v for j, v in zip(row, q)) for row in jacobian)
        self.robot_rate = rate if all(math.isfinite(v) for v in rate) else ()
        self.jacobian, self.gain = jacobian, gain

    def predict(self, config: FeedForward, robot: tuple[float, ...]) -> tuple[float, ...]:
        """A silent period: advance the error estimate by the model, e-hat += (J-hat q_dot
        + w) dt, with ``robot`` the rate of the command applied since; return it. The
        first silent period replaces w by its average over the heard windows (``smooth``):
        the coast, and the filter when the source sounds again, go on from it."""
        n = len(self.error)
        if not self.silent and len(self.smoothed) == n:
            self.rate = self.smoothed
        self.silent = True
        robot = robot if len(robot) == n else (0.0,) * n
        dt = config.period * max(self.pending, 1)
        self.pending = 0
        predicted = tuple(e + (jq + w) * dt for e, jq, w in zip(self.error, robot, self.rate))
        if all(math.isfinite(v) for v in predicted):
            self.error = predicted
        return self.error

    def coasting(self, config: FeedForward) -> bool:
        """Whether a silent step may still coast on the source's rate (see ``coast``)."""
        return bool(self.jacobian) and len(self.error) == len(self.jacobian) and (
            self.pending * config.period <= config.coast
        )  # fmt: skip
