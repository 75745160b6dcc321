"""The live robot as a :class:`~auralservo.loop.World`: the sound card hears, the robot moves.

:meth:`LiveWorld.reset` opens the device and waits for the first energy window;
:meth:`LiveWorld.step` passes the servo's command through the safety checks and the motion
limits, publishes it to every sink (the output and the logs), then waits for the next
window. While it waits it re-publishes at the publishing rate, so the robot hears from it
steadily; when the device fails it publishes the stop, with the reason, and tries to reopen
the device. It never blocks for longer than one publishing period without publishing.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Sequence
from typing import Protocol

import numpy as np

from ..core.law import Command
from ..core.servo import ServoStep
from ..loop import Observation, Transition
from ..sensing.capture import DeviceError
from .realtime import HotLoop
from .report import Report
from .safety import MotionLimiter, MotionLimits, SafetyConfig, SafetyMonitor
from .sources import Window

__all__ = ["LiveWorld", "Sink", "WindowSource"]

log = logging.getLogger(__name__)
_ZERO = Command(0.0, 0.0)


class Sink(Protocol):
    """Where published commands go: the robot's output and the logs."""

    def write(self, report: Report) -> None: ...

    def close(self) -> None: ...


class WindowSource(Protocol):
    live: bool

    def open(self) -> None: ...

    def next(self, timeout: float) -> Window | None: ...

    def stats(self): ...

    def close(self) -> None: ...


class LiveWorld:
    """A :class:`~auralservo.loop.World` closed through a live (or recorded) audio source.

    Parameters
    ----------
    source:
        A :class:`~auralservo.live.sources.CaptureSource` or a
        :class:`~auralservo.live.sources.WavSource`.
    sinks:
        Each gets every published :class:`~auralservo.live.report.Report`, in order; the
        first is the robot's output (latencies are measured to its return), then the logs.
    desired_energy:
        The taught E*, which scales the signal floor.
    rate:
        The publishing rate in Hz (the source's window rate).
    duration:
        Seconds after the first window at which the episode is truncated (None: until
        stopped).
    reopen_interval:
        Seconds between attempts to reopen a failed device.
    hot_loop:
        Interpreter settings while a live source runs (see
        :mod:`~auralservo.live.realtime`): True for the defaults, False to leave the
        interpreter alone. A file's source (replay) never changes them.
    """

    def __init__(
        self,
        source: WindowSource,
        sinks: Sequence[Sink],
        desired_energy: float,
        rate: float = 20.0,
        safety: SafetyConfig | None = None,
        limits: MotionLimits | None = None,
        duration: float | None = None,
        reopen_interval: float = 1.0,
        hot_loop: HotLoop | bool = True,
    ) -> None:
        self.source = source
        self.sinks = list(sinks)
        self.rate = float(rate)
        self.safety = SafetyMonitor(safety or SafetyConfig(), desired_energy)
        self.limiter = MotionLimiter(limits or MotionLimits())
        self.duration = duration
        self.reopen_interval = reopen_interval
        if hot_loop is True:
            hot_loop = HotLoop()
        self.hot_loop = hot_loop if hot_loop and source.live else None
        self.stop_requested = threading.Event()
        self.latencies: list[float] = []  # seconds, block arrival -> publish, per window
        self.last_report: Report | None = None
        self._t0 = 0.0
        self._t_first: float | None = None
        self._audio_t = 0.0
        self._window: Window | None = None
        self._step: ServoStep | None = None
        self._fresh = False
        self._open = False
        self._next_reopen = 0.0
        self._last_publish = time.monotonic()
        self._fresh_last = False

    # -- the World protocol -----------------------------------------------------------
    @property
    def dt(self) -> float:
        return 1.0 / self.rate

    def reset(self, seed: object = None) -> Observation:
        """Open the source and wait for its first window (publishing stops meanwhile)."""
        self.limiter.reset()
        if self.hot_loop is not None:
            self.hot_loop.start()  # start-up is over; its collection before any audio
        self._t0 = time.monotonic()
        self._step = None
        self._try_open(force=True)
        self._t_first = None
        window = self._wait_window()
        self._t_first = self._now()
        if window is None:
            raise RuntimeError(f"no audio from the source ({self.safety.device_error or 'stop'})")
        return self._observe(window)

    def observe(self, observation: Observation, step: ServoStep) -> None:
        """``on_step`` hook of :func:`~auralservo.loop.drive`: the servo's answer."""
        self._step = step
        self.safety.servo_step(step)

    def step(self, command: Command) -> Transition:
        """Publish ``command`` through safety and limits, then hear the next window."""
        self._publish(command)
        window = self._wait_window()
        if window is None:
            ended = "stopped" if self.stop_requested.is_set() else "end of audio"
            truncated = self.duration is not None and self._elapsed() >= self.duration
            obs = Observation(self._elapsed(), math.nan, math.nan)
            return Transition(obs, terminated=not truncated, truncated=truncated,
                              reason="duration" if truncated else ended)  # fmt: skip
        return Transition(self._observe(window))

    # -- stopping ---------------------------------------------------------------------
    def shutdown(self, reason: str = "shutdown") -> None:
        """Ramp the command down at the deceleration limit, publish zero, close everything."""
        steps = int(math.ceil(self.limiter.limits.stop_time() * self.rate)) + 1
        try:
            for _ in range(steps):
                if self.limiter.last == _ZERO:
                    break
                if self.source.live:
                    time.sleep(self.dt)
                self._publish(_ZERO, reason=reason, heartbeat=True)
            self.limiter.last = _ZERO  # at the latest the ramp ended here
            self._publish(_ZERO, reason=reason, heartbeat=True)
        finally:
            self.close()

    def close(self) -> None:
        if self.hot_loop is not None:
            self.hot_loop.stop()
        self.source.close()
        self._open = False
        for sink in self.sinks:
            try:
                sink.close()
            except Exception as exc:  # one failing sink must not keep the others open
                log.warning("closing %s: %s", type(sink).__name__, exc)

    # -- internals --------------------------------------------------------------------
    def _now(self) -> float:
        return time.monotonic() - self._t0 if self.source.live else self._audio_t

    def _elapsed(self) -> float:
        """Seconds since the first window (the duration counts from there)."""
        return 0.0 if self._t_first is None else self._now() - self._t_first

    def _try_open(self, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now < self._next_reopen:
            return
        self._next_reopen = now + self.reopen_interval
        try:
            self.source.open()
        except DeviceError as exc:
            self._open = False
            self.safety.device_failed(str(exc))
            log.warning("%s; retrying in %.1f s", exc, self.reopen_interval)
            return
        self._open = True
        self.safety.device_ok(self._now())

    def _wait_window(self) -> Window | None:
        """The next window; heartbeats at the publishing rate while none comes."""
        while not self.stop_requested.is_set():
            if self.duration is not None and self._elapsed() >= self.duration:
                return None
            if not self._open:
                self._try_open()
                if not self._open:
                    self._heartbeat_wait()
                    continue
            # The next window is due one period after the last; a heartbeat goes out only
            # when it is late by a quarter period, then every period while none comes.
            wait = self._last_publish + (1.25 if self._fresh_last else 1.0) * self.dt
            try:
                window = self.source.next(max(wait - time.monotonic(), 0.0))
            except DeviceError as exc:
                self.source.close()
                self._open = False
                self.safety.device_failed(str(exc))
                self._next_reopen = time.monotonic() + self.reopen_interval
                log.warning("%s; the robot is stopped", exc)
                self._publish(_ZERO, heartbeat=True)
                continue
            if window is not None:
                return window
            if not self.source.live:
                return None  # end of the file
            self._publish(self._step.command if self._step else _ZERO, heartbeat=True)
        return None

    def _heartbeat_wait(self) -> None:
        if self._step is not None or self.limiter.last != _ZERO:
            self._publish(_ZERO, heartbeat=True)
        time.sleep(self.dt)

    def _observe(self, window: Window) -> Observation:
        self._window = window
        self._audio_t = window.t
        self._fresh = True
        self.safety.feature_update(self._now(), 0.5 * (window.e_left + window.e_right))
        return Observation(self._now(), window.e_left, window.e_right, itd=window.itd)

    def _publish(self, command: Command, reason: str = "", heartbeat: bool = False) -> None:
        now = self._now()
        reason = reason or self.safety.reason(now)
        sent = self.limiter(_ZERO if reason else command, now)
        fresh = self._fresh and not heartbeat
        self._fresh = self._fresh and heartbeat
        step, window = self._step, self._window
        loop_ms = math.nan
        if fresh and window is not None and math.isfinite(window.arrival):
            latency = time.monotonic() - window.arrival
            loop_ms = 1e3 * latency
        stats = self.source.stats()
        report = Report(
            t=now, command=sent, status=step.status.value if step else "starting", reason=reason,
            e_left=window.e_left if window else math.nan,
            e_right=window.e_right if window else math.nan,
            itd=window.itd if window else math.nan,
            features=step.features if step else (), errors=step.error if step else (),
            gain=step.gain if step else math.nan, loop_ms=loop_ms, fresh=fresh,
            lost=stats.as_dict(),
        )  # fmt: skip
        published = math.nan
        for k, sink in enumerate(self.sinks):
            sink.write(report)
            if k == 0:  # the first sink is the robot's output: the command is out now
                published = time.monotonic()
        self._last_publish, self._fresh_last = time.monotonic(), fresh
        if math.isfinite(loop_ms) and math.isfinite(published):
            self.latencies.append(published - window.arrival)
        self.last_report = report
        if self.hot_loop is not None:
            self.hot_loop.safe_point()  # the command is out; the next is ~one period away

    def latency_summary(self) -> dict[str, float]:
        """Median and 99th percentile (ms) of block arrival -> published command."""
        if not self.latencies:
            return {"n": 0, "median_ms": math.nan, "p99_ms": math.nan}
        a = 1e3 * np.asarray(self.latencies)
        return {"n": int(a.size), "median_ms": float(np.median(a)),
                "p99_ms": float(np.percentile(a, 99))}  # fmt: skip
