"""Activity detection on the two channels: signal or silence, with hysteresis.

The source becomes active when the mean energy (E_left + E_right) / 2 of ``attack``
windows in a row rises ``on_db`` above the noise floor
(:class:`~auralservo.sensing.noise_floor.NoiseFloor`, learned from the silent windows),
and stays active until it falls below ``off_db`` above it for ``hangover`` seconds: a
burst of noise one window long does not start it, and the floor does not learn from a
short dip inside a word. A window is *heard* (worth servoing on) when the source is
active, that window and the one before are above ``off_db``, and it is at most ``drop_db``
below the one before: a window at the floor says nothing of the source, even inside the
hangover, and a window that straddles the start or the end of a burst holds part silence
(its energy too low: the robot would lunge forward).

Energies alone cannot tell a stationary source from noise, so the floor needs a
silence. After teaching (where the floor is measured with the source silent), the run
starts from the teaching place's floor and replaces it with the first silent windows it
hears; with ``start_silent`` the run is known to start before the source sounds, and its
first window sets the floor (needed when the run's zone is noisier than the teaching
place: its noise would otherwise pass for the source). Until some floor is known the
first window sets it. :class:`ActivityDetector` is the immutable configuration (a field of the
servo's configuration); :class:`ActivityState` is the servo's state for it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from .noise_floor import MinimumStatistics, NoiseFloor

__all__ = ["ActivityDetector", "ActivityState", "SILENCES", "FLOORS"]

#: What the servo does through a silence: hold still, or act on the features predicted
#: from its own motion (:mod:`auralservo.core.silence`) for at most ``max_silence`` s.
SILENCES = ("hold", "predict")
#: Where the noise floor comes from: the windows judged silent, or minimum statistics.
FLOORS = ("silence", "minimum")


def _number(name: str, value: object, lo: float, hi: float = math.inf) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise TypeError(f"activity {name} must be a number, got {value!r}")
    if not (math.isfinite(value) and lo <= value <= hi):
        raise ValueError(f"activity {name} must lie in [{lo:g}, {hi:g}], got {value!r}")
    return float(value)


@dataclass(frozen=True)
class ActivityDetector:
    """Configuration: thresholds above the floor (dB), timings (s), and what silence does.

    ``period`` is the control period (s). ``hold``: through silences the servo sends
    zero (it holds still) instead of servoing on the noise. ``subtract``: the floor is
    subtracted from both channels before the features, at teaching and at run time.
    ``keep`` is the fraction of a window's energy kept at least after subtraction.
    ``silence``: ``"hold"`` (the robot holds still through silences; with the
    feed-forward it coasts on the filter's prediction) or ``"predict"`` (the law acts on
    the error predicted from the robot's own commands, e-hat += J-hat q_dot dt, plus the
    feed-forward's source rate when it is on) for at most ``max_silence`` seconds of one
    silence, then holds. The prediction starts from the heard errors filtered with the
    same model over ``predict_tau`` seconds (0: the last window's error).
    ``average``: the features read each channel's energy averaged over the heard windows
    of the last ``average`` seconds of the current burst (a box average; 0: the window
    alone). Over a whole period of a source's amplitude modulation (speech's syllables,
    about 4 Hz: 0.25 s) the box average cancels it, so the energy error is the source's
    mean level, not the phase of its syllable. With it, ``drop_db`` applies to the
    average: a window that would pull the burst's average down by more than ``drop_db``
    (a reverberant tail, a burst's end) is not heard, while a syllable's trough, which
    moves one window by several dB, hardly moves the average.
    ``aging``: the average's span is the last ``average`` seconds of time, so that a
    window refused by ``drop_db`` still ages it. Without it the span is the last heard
    windows: once a loud window is in it, every window quieter by about the span's mean is
    refused and the span does not move, until the burst ends; a source that never pauses
    (continuous speech) is then read at its loudest windows only.
    ``floor``: ``"silence"`` (the floor averages the windows judged silent) or
    ``"minimum"`` (minimum statistics: the minimum of each channel's energy, smoothed
    over ``smoothing`` seconds, over the last ``span`` seconds, divided by its expected
    shortfall when ``bias``; :class:`~auralservo.sensing.noise_floor.MinimumStatistics`),
    which needs no known silence, only a pause of the source within each span. The run
    finds its own floor from its first window on. With ``gated`` the tracker takes in only
    the windows the detector does not call active, so a source that sounds on for longer
    than the span does not become the floor once a pause has set it.
    """

    period: float = 0.05
    on_db: float = 2.0
    off_db: float = 1.0
    hangover: float = 0.3
    attack: int = 2
    drop_db: float = 1.0
    tau: float = 2.0
    hold: bool = True
    subtract: bool = False
    keep: float = 0.01
    start_silent: bool = False
    silence: str = "hold"
    max_silence: float = 2.0
    predict_tau: float = 0.5
    average: float = 0.0
    floor: str = "silence"
    span: float = 3.0
    smoothing: float = 0.15
    bias: bool = True
    gated: bool = True
    aging: bool = False

    def __post_init__(self) -> None:
        init = object.__setattr__
        init(self, "period", _number("period", self.period, 1e-6))
        init(self, "on_db", _number("on_db", self.on_db, 0.0, 60.0))
        init(self, "off_db", _number("off_db", self.off_db, 0.0, 60.0))
        if self.off_db > self.on_db:
            raise ValueError(
                f"activity off_db ({self.off_db}) must not exceed on_db ({self.on_db})"
            )
        init(self, "hangover", _number("hangover", self.hangover, 0.0, 60.0))
        init(self, "tau", _number("tau", self.tau, 1e-6))
        init(self, "drop_db", _number("drop_db", self.drop_db, 0.0, 60.0))
        init(self, "keep", _number("keep", self.keep, 1e-9, 1.0))
        if isinstance(self.attack, bool) or not isinstance(self.attack, int) or self.attack < 1:
            raise ValueError(f"activity attack must be an integer >= 1, got {self.attack!r}")
        if self.silence not in SILENCES:
            raise ValueError(
                f"activity silence must be one of {', '.join(SILENCES)}, got {self.silence!r}"
            )
        init(self, "max_silence", _number("max_silence", self.max_silence, 0.0, 1e6))
        init(self, "predict_tau", _number("predict_tau", self.predict_tau, 0.0, 1e6))
        init(self, "average", _number("average", self.average, 0.0, 60.0))
        if self.floor not in FLOORS:
            raise ValueError(
                f"activity floor must be one of {', '.join(FLOORS)}, got {self.floor!r}"
            )
        init(self, "span", _number("span", self.span, 1e-6, 1e6))
        init(self, "smoothing", _number("smoothing", self.smoothing, 1e-6, 1e6))
        for name in ("hold", "subtract", "start_silent", "bias", "gated", "aging"):
            value = getattr(self, name)
            if not isinstance(value, bool):
                raise TypeError(f"activity {name} must be true or false, got {value!r}")

    def start(self) -> ActivityState:
        return ActivityState()


@dataclass
class ActivityState:
    """Whether the source is heard now, the noise floor, and the hysteresis counters."""

    active: bool = False
    heard: bool = False
    floor: NoiseFloor = field(default_factory=NoiseFloor)
    above: int = 0  # consecutive windows above on_db
    quiet: float = 0.0  # seconds below off_db while active
    steps: int = 0
    last_db: float = -math.inf  # the previous window, dB above the floor
    recent: tuple[tuple[float, float], ...] = ()  # heard windows of this burst (``average``)
    recent_at: tuple[int, ...] = ()  # the step each was heard at (``aging``)
    filled: bool = False  # this burst's span has been full once (``aging``)
    minimum: MinimumStatistics = field(default_factory=MinimumStatistics)

    def reset(self) -> None:
        self.active, self.heard, self.above, self.quiet, self.steps = False, False, 0, 0.0, 0
        self.last_db = -math.inf
        self.recent, self.recent_at, self.filled = (), (), False
        self.floor.reset()
        self.minimum.reset()

    def mean_recent(self) -> tuple[float, float]:
        """The heard windows of this burst over the last ``average`` seconds, averaged
        (each channel; the current window included once it is heard)."""
        k = len(self.recent)
        return sum(v[0] for v in self.recent) / k, sum(v[1] for v in self.recent) / k

    def _averaging(self, config: ActivityDetector, left: float, right: float) -> bool:
        """With ``average``: whether the window keeps the burst's average within
        ``drop_db`` of what it was (a window of a reverberant tail or a burst's end pulls
        it down; a syllable's trough, averaged over its period, hardly moves it); if so it
        joins the average."""
        n = max(1, int(round(config.average / config.period)))
        if config.aging:
            return self._averaging_in_time(config, n, left, right)
        recent = (*self.recent[-(n - 1):], (left, right)) if n > 1 else ((left, right),)
        if len(self.recent) >= n:  # a full span (a partial one cannot judge a trough)
            before = sum(a + b for a, b in self.recent)
            after = sum(a + b for a, b in recent)
            if after * len(self.recent) < before * len(recent) * 10 ** (-config.drop_db / 10):
                return False
        self.recent = recent
        return True

    def _averaging_in_time(self, config: ActivityDetector, n: int, left: float,
                           right: float) -> bool:  # fmt: skip
        """``aging``: the same judgement over spans of time. The span before this window
        holds the heard windows of the last ``n`` steps, the span after it the heard
        windows of the last ``n - 1`` steps and this one; the window is refused when the
        mean after falls more than ``drop_db`` below the mean before (judged once the
        burst's span has been full). A refused window is a hole that ages out."""
        now = self.steps
        kept = [(v, s) for v, s in zip(self.recent, self.recent_at) if s >= now - n]
        after = [(v, s) for v, s in kept if s > now - n]
        after.append(((left, right), now))
        if self.filled and kept:
            before = sum(v[0] + v[1] for v, _ in kept) / len(kept)
            mean = sum(v[0] + v[1] for v, _ in after) / len(after)
            if mean < before * 10 ** (-config.drop_db / 10):
                self.recent = tuple(v for v, _ in kept)
                self.recent_at = tuple(s for _, s in kept)
                return False
        self.recent = tuple(v for v, _ in after)
        self.recent_at = tuple(s for _, s in after)
        self.filled = self.filled or len(after) >= n
        return True

    def restart(self, config: ActivityDetector) -> None:
        """Teaching is over: the run's first silence replaces the floor (or, with
        ``start_silent``, its first window sets it)."""
        self.active, self.heard, self.above, self.quiet = False, False, 0, 0.0
        self.last_db = -math.inf
        self.recent, self.recent_at, self.filled = (), (), False
        self.minimum.reset()
        if config.start_silent:
            self.floor.reset()
        else:
            self.floor.restart()

    def update(self, config: ActivityDetector, left: float, right: float) -> bool:
        """Take one window's energies; return whether it is heard (see the module)."""
        self.steps += 1
        floor = self.floor
        tracking = config.floor == "minimum"
        if not floor.known or (tracking and self.minimum.floor is None):
            if tracking:
                self._track(config, left, right)
            else:
                floor.learn(left, right, 1.0)
            self.heard = False
            return False
        level = 0.5 * (left + right)
        noise = 0.5 * (floor.left + floor.right)  # type: ignore[operator]
        ratio_db = 10.0 * math.log10(level / noise) if level > 0 and noise > 0 else (
            math.inf if level > 0 else -math.inf
        )  # fmt: skip
        if self.active:
            if ratio_db < config.off_db:
                self.quiet += config.period
                if self.quiet >= config.hangover:
                    self.active, self.above, self.quiet = False, 0, 0.0
                    self.recent = ()  # the next burst is averaged afresh
                    self.recent_at, self.filled = (), False
            else:
                self.quiet = 0.0
        else:
            self.above = self.above + 1 if ratio_db > config.on_db else 0
            if self.above >= config.attack:
                self.active, self.quiet = True, 0.0
        if tracking:
            if not (config.gated and self.active):
                self._track(config, left, right)
        elif not self.active and self.above == 0:
            floor.learn(left, right, config.period / config.tau)
        last, self.last_db = self.last_db, ratio_db
        self.heard = self.active and ratio_db >= config.off_db and last >= config.off_db
        if self.heard:
            if config.average > 0.0:
                self.heard = self._averaging(config, left, right)
            else:
                self.heard = ratio_db >= last - config.drop_db
        return self.heard

    def _track(self, config: ActivityDetector, left: float, right: float) -> None:
        """One window into the minimum-statistics tracker; its value becomes the floor."""
        value = self.minimum.update(left, right, config.period, config.smoothing,
                                    config.span, config.bias)  # fmt: skip
        if value is not None:
            self.floor.left, self.floor.right = value
            self.floor.windows += 1
