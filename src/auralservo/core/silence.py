"""Through a silence: the features predicted from the robot's own motion.

While the source is silent the windows say nothing of it. Instead of holding still, the
servo can keep acting on a prediction of the error from the interaction model (eq. 3
with the approximated J-hat of eq. 41): each silent period,

    e-hat(t + dt) = e-hat(t) + J-hat q_dot dt,

q_dot the command sent over that period, and the law computes its next command from
e-hat with the last J-hat heard and the gain at ||e-hat||. For a static source this is
exact up to J-hat's error (the source does not move, only the robot). With the
feed-forward, its filtered source rate is added (the feed-forward's coast). The
prediction runs for at most ``max_silence`` seconds of one silence, then the robot holds
still until the source is heard again.

:class:`SilencePrediction` is the servo's state for it (plain data: compared, copied,
pickled), reset by :meth:`~auralservo.core.servo.Servo.reset`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["SilencePrediction"]


@dataclass
class SilencePrediction:
    """The error last heard (then predicted), the J-hat and rate of the last command, and
    how long the current silence has been predicted through (s)."""

    error: tuple[float, ...] = ()
    jacobian: tuple[tuple[float, ...], ...] = ()
    rate: tuple[float, ...] = ()  # J-hat q_dot of the last command
    silent: float = 0.0

    def reset(self) -> None:
        self.error, self.jacobian, self.rate, self.silent = (), (), (), 0.0

    def heard(
        self, error: tuple[float, ...], jacobian: tuple[tuple[float, ...], ...],
        q: tuple[float, ...], rate: tuple[float, ...], period: float, tau: float,
    ) -> None:  # fmt: skip
        """A heard window: its error, the J-hat it was servoed with, the command sent, and
        ``rate``, the J-hat q_dot of the command applied since the last window.

        The error the prediction starts from is filtered with the same model: e-hat +=
        rate dt, then e-hat moves ``period / tau`` of the way to the measured error. One
        window's error carries that window's fluctuation; the closed loop corrects it at
        the next window while the source sounds, but a prediction through a whole
        silence would act on it all that time.
        """
        n = len(error)
        if len(self.error) != n or tau <= 0.0:
            self.error = tuple(error)
        else:
            base = self.error
            if len(rate) == n:
                base = tuple(b + r * period for b, r in zip(base, rate))
            k = min(1.0, period / tau)
            filtered = tuple(b + k * (e - b) for b, e in zip(base, error))
            self.error = filtered if all(math.isfinite(v) for v in filtered) else tuple(error)
        self.jacobian, self.silent = jacobian, 0.0
        self._commanded(q)

    def _commanded(self, q: tuple[float, ...]) -> None:
        rate = tuple(sum(j * v for j, v in zip(row, q)) for row in self.jacobian)
        self.rate = rate if all(math.isfinite(v) for v in rate) else ()

    def can_predict(self, period: float, max_silence: float) -> bool:
        """Whether a silent period may still be predicted through (``max_silence``)."""
        return bool(self.jacobian) and len(self.error) == len(self.jacobian) and (
            self.silent + period <= max_silence + 1e-9
        )  # fmt: skip

    def take(self) -> tuple[float, ...]:
        """The rate J-hat q_dot of the last command, forgotten once taken (a step that
        stops sends no command, so the next prediction counts no robot motion)."""
        rate, self.rate = self.rate, ()
        return rate

    def advance(self, period: float, rate: tuple[float, ...]) -> tuple[float, ...]:
        """One silent period: e-hat += J-hat q_dot dt with ``rate`` (:meth:`take`)."""
        self.silent += period
        if len(rate) == len(self.error):
            predicted = tuple(e + r * period for e, r in zip(self.error, rate))
            if all(math.isfinite(v) for v in predicted):
                self.error = predicted
        return self.error

    def predicted(self, q: tuple[float, ...]) -> None:
        """Record the command sent on a predicted error (the next period's rate)."""
        self._commanded(q)
