"""Energy windows on a fixed schedule, from a sound card or from a recorded file.

Both sources frame the audio as the paper does (256-sample frames, energy over the last 10
frames, eq. 8) with :class:`~auralservo.sensing.energies.StreamingEnergyEstimator`, and
emit the latest window every ``samplerate / rate`` samples, so commands follow the sound
card's clock at the publishing rate on average (20 Hz: every 9 or 10 frames).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ..core.paper import FRAME_LENGTH, FRAMES_PER_WINDOW, SAMPLE_RATE
from ..sensing.capture import AudioCapture, CaptureStats, DeviceError
from ..sensing.energies import StreamingEnergyEstimator

__all__ = ["Window", "WindowScheduler", "CaptureSource", "WavSource", "DeviceError"]


class Window(NamedTuple):
    """One energy window: its end time (s, on the audio clock), energies, and the
    monotonic arrival time of the block that completed it (NaN for a file)."""

    t: float
    e_left: float
    e_right: float
    arrival: float


class WindowScheduler:
    """Feeds blocks to the estimator and emits the latest window at a fixed rate."""

    def __init__(self, rate: float, samplerate: int = SAMPLE_RATE) -> None:
        if not (math.isfinite(rate) and rate > 0):
            raise ValueError(f"rate must be a finite number > 0 Hz, got {rate}")
        self.samplerate = samplerate
        self.period = samplerate / rate  # samples between windows, maybe fractional
        min_rate = samplerate / (FRAME_LENGTH * FRAMES_PER_WINDOW * 4)
        if rate > samplerate / FRAME_LENGTH or rate < min_rate:
            raise ValueError(
                f"rate must lie between {min_rate:.2f} and {samplerate / FRAME_LENGTH:.1f} Hz "
                f"(one window per 4 windows to one per frame), got {rate}"
            )
        self.estimator = StreamingEnergyEstimator(fs=samplerate, hop=1)
        self._next = float(self.estimator.window_length)
        self.skipped = 0  # scheduled windows superseded by a newer one before use

    def reset(self) -> None:
        self.estimator.reset()
        self._next = float(self.estimator.window_length)

    def feed(self, block: np.ndarray, arrival: float) -> Window | None:
        """The newest scheduled window completed by ``block``, or None."""
        due = None
        for r in self.estimator.update(block):
            if r.sample >= self._next:
                if due is not None:
                    self.skipped += 1
                due = r
                while self._next <= r.sample:
                    self._next += self.period
        if due is None:
            return None
        return Window(due.sample / self.samplerate, due.e_left, due.e_right, arrival)


class CaptureSource:
    """Windows from a live :class:`~auralservo.sensing.capture.AudioCapture`.

    ``on_audio(block)`` sees every captured (n, 2) block, e.g. to record it to WAV.
    """

    live = True

    def __init__(
        self,
        capture: AudioCapture,
        rate: float,
        on_audio: Callable[[np.ndarray], None] | None = None,
        stall_timeout: float = 1.0,
        start_timeout: float = 5.0,
    ) -> None:
        self.capture = capture
        self.scheduler = WindowScheduler(rate, capture.samplerate)
        self.on_audio = on_audio
        self.stall_timeout = stall_timeout
        self.start_timeout = start_timeout
        self._last_block = math.inf

    def open(self) -> None:
        """Open (or reopen) the device; raises DeviceError."""
        self.scheduler.reset()
        self.capture.open()
        self._last_block = time.monotonic() + self.start_timeout - self.stall_timeout

    def next(self, timeout: float) -> Window | None:
        """The next window within ``timeout`` s, or None; raises DeviceError on failure,
        including a stream that delivers nothing for ``stall_timeout`` s (some hosts stall
        silently when a device goes away)."""
        deadline = time.monotonic() + timeout
        while True:
            block = self.capture.read(deadline - time.monotonic())
            if block is None:
                if time.monotonic() - self._last_block > self.stall_timeout:
                    raise DeviceError(
                        f"device: no audio for {self.stall_timeout:.1f} s (stalled or gone)"
                    )
                return None
            self._last_block = block.arrival
            if self.on_audio is not None:
                self.on_audio(block.data)
            window = self.scheduler.feed(block.data, block.arrival)
            if window is not None:
                return window

    def stats(self) -> CaptureStats:
        return self.capture.stats()

    def close(self) -> None:
        self.capture.close()


class WavSource:
    """Windows from a two-channel (or wider) audio file, as fast as they can be computed."""

    live = False

    def __init__(
        self, path: str | Path, rate: float, channels: tuple[int, int] = (0, 1)
    ) -> None:
        import soundfile as sf

        self.path = Path(path)
        try:
            info = sf.info(str(self.path))
        except Exception as exc:  # soundfile raises its own LibsndfileError / RuntimeError
            raise ValueError(f"FILE: cannot read audio file {str(self.path)!r}: {exc}") from None
        if info.channels < 2 or max(channels) >= info.channels:
            raise ValueError(
                f"FILE: {self.path} has {info.channels} channel(s); channels {channels} needed"
            )
        self.samplerate = int(info.samplerate)
        self.channels = channels
        self.scheduler = WindowScheduler(rate, self.samplerate)
        self._blocks = None

    def open(self) -> None:
        import soundfile as sf

        self.scheduler.reset()
        self._blocks = sf.blocks(str(self.path), blocksize=FRAME_LENGTH, dtype="float32",
                                 always_2d=True)  # fmt: skip

    def next(self, timeout: float = 0.0) -> Window | None:
        """The next window, or None at the end of the file."""
        pick = list(self.channels)
        for block in self._blocks:
            window = self.scheduler.feed(block[:, pick], float("nan"))
            if window is not None:
                return window
        return None

    def stats(self) -> CaptureStats:
        return CaptureStats(0, 0, 0, 0, 0, 0.0)

    def close(self) -> None:
        self._blocks = None
