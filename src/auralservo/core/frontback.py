"""Front or back, resolved actively: a short rotation whose effect on the ILD tells them.

With the source at bearing beta (counter-clockwise from forward), the log-ILD
ln rho = ln(E_right / E_left) behaves as -k sin(beta), k > 0 (eqs. 7-10: the nearer
microphone is the louder). A rotation by delta (counter-clockwise) changes beta into
beta - delta, so d(ln rho)/d(delta) = k cos(beta): positive with the source in front,
negative with it behind. The ILD alone gives no such sign, which is why the paper's law
first drives away from a source behind (and, in a room, into a wall).

:class:`FrontBackProbe` is the configuration; :class:`FrontBackState` its state machine,
run by the servo before it servos:

- ``probe``: rotate in place at ``rate`` for ``duration`` seconds, recording
  (angle turned, ln rho) for each window;
- the slope of ln rho against the angle (least squares) decides: front when >= 0;
- ``turn`` (only when behind): rotate in place towards the louder side by ``turn`` rad;
- ``servo``: hand over to the law.

With ``reprobe`` the probe runs again whenever the mean energy has fallen by
``fall_db`` while the robot drove forward since the last probe (the source went behind).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .checks import positive

__all__ = ["FrontBackProbe", "FrontBackState", "PROBE_PHASES"]

#: The probe's phases, in order.
PROBE_PHASES = ("probe", "turn", "servo")


@dataclass(frozen=True)
class FrontBackProbe:
    """Configuration: control period (s), probe rotation rate (rad/s) and duration (s),
    the windows skipped at its start (``settle``), the turn made when the source is
    behind (rad), and the re-probe rule."""

    period: float = 0.05
    rate: float = 0.5
    duration: float = 2.0
    settle: int = 2
    turn: float = 0.75 * math.pi
    reprobe: bool = False
    fall_db: float = 3.0

    def __post_init__(self) -> None:
        init = object.__setattr__
        for name in ("period", "rate", "duration", "turn", "fall_db"):
            init(self, name, positive(f"front/back {name}", getattr(self, name)))
        if self.turn > 2 * math.pi:
            raise ValueError(f"front/back turn must be at most 2 pi rad, got {self.turn!r}")
        if isinstance(self.settle, bool) or not isinstance(self.settle, int) or self.settle < 0:
            raise ValueError(f"front/back settle must be an integer >= 0, got {self.settle!r}")
        if self.settle + 2 > self.duration / self.period:
            raise ValueError(
                "front/back duration must cover settle + 2 windows at the period, got "
                f"{self.duration} s at {self.period} s with settle = {self.settle}"
            )
        if not isinstance(self.reprobe, bool):
            raise TypeError(f"front/back reprobe must be true or false, got {self.reprobe!r}")

    def start(self) -> FrontBackState:
        return FrontBackState()


@dataclass
class FrontBackState:
    """The probe's phase, the angle turned in it, its (angle, ln rho) samples, what it
    decided (``"front"``, ``"behind"`` or ``""``), and the energy reference for re-probing."""

    phase: str = "probe"
    elapsed: float = 0.0
    angle: float = 0.0
    samples: tuple[tuple[float, float], ...] = ()
    decided: str = ""
    direction: float = 0.0
    probes: int = 0
    reference_db: float | None = None

    def reset(self) -> None:
        self.__init__()  # type: ignore[misc]

    def _begin_probe(self) -> None:
        self.phase, self.elapsed, self.angle, self.samples = "probe", 0.0, 0.0, ()
        self.reference_db = None

    def step(
        self, config: FrontBackProbe, rho: float, energy: float, angular_limit: float
    ) -> tuple[float, float] | None:
        """One window: (u, omega) while probing or turning; None once the law drives."""
        if self.phase == "servo":
            if not config.reprobe or not (energy > 0 and math.isfinite(energy)):
                return None
            level = 10.0 * math.log10(energy)
            if self.reference_db is None or level > self.reference_db:
                self.reference_db = level  # the loudest since the last probe
            elif level < self.reference_db - config.fall_db:
                self._begin_probe()
            if self.phase == "servo":
                return None
        if self.phase == "probe":
            if self.elapsed == 0.0:
                self.probes += 1
            if rho > 0 and math.isfinite(rho):
                self.samples = (*self.samples, (self.angle, math.log(rho)))
            if self.elapsed + 0.5 * config.period < config.duration:
                omega = min(config.rate, angular_limit)
                self.elapsed += config.period
                self.angle += omega * config.period
                return (0.0, omega)
            self._decide(config)
            if self.decided == "behind":
                self.phase, self.elapsed, self.angle = "turn", 0.0, 0.0
            else:
                self.phase = "servo"
                return None
        # turn towards the louder side until ``turn`` rad are done
        omega = angular_limit * self.direction
        if self.angle + abs(omega) * config.period > config.turn + 1e-12:
            omega = self.direction * max(config.turn - self.angle, 0.0) / config.period
        self.angle += abs(omega) * config.period
        if self.angle >= config.turn - 1e-9:
            self.phase = "servo"
        return (0.0, omega)

    def _decide(self, config: FrontBackProbe) -> None:
        """Least-squares slope of ln rho against the angle: front if >= 0 (module doc)."""
        used = self.samples[config.settle :]
        n = len(used)
        if n < 2:
            self.decided, self.direction = "front", 0.0
            return
        ma = sum(a for a, _ in used) / n
        ml = sum(v for _, v in used) / n
        sxx = sum((a - ma) ** 2 for a, _ in used)
        sxy = sum((a - ma) * (v - ml) for a, v in used)
        slope = sxy / sxx if sxx > 0 else 0.0
        self.decided = "front" if slope >= 0 else "behind"
        # the louder side now: the last few windows' ln rho (< 0: left louder, turn CCW)
        tail = [v for _, v in used[-3:]]
        last = sum(tail) / len(tail)
        self.direction = 1.0 if last <= 0 else -1.0
        self.samples = ()
