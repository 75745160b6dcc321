"""Energy windows on a fixed schedule, from a sound card or from a recorded file.

Both sources frame the audio as the paper does (256-sample frames, energy over the last 10
frames, eq. 8) with :class:`~auralservo.sensing.energies.StreamingEnergyEstimator`, and
emit the latest window every ``samplerate / rate`` samples, so commands follow the sound
card's clock at the publishing rate on average (20 Hz: every 9 or 10 frames).

Given the microphones' spacing, each emitted window also carries its ITD, by GCC-PHAT
(:func:`~auralservo.sensing.itd.gcc_phat_itd`) over the same samples as its energies; it
is computed only for the windows emitted, so a task without the ITD pays nothing.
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
from ..sensing.itd import gcc_phat_itd, max_itd
from ..sensing.preemphasis import FULL_BAND, SensingBand

__all__ = ["Window", "WindowScheduler", "CaptureSource", "WavSource", "DeviceError"]


class Window(NamedTuple):
    """One energy window: its end time (s, on the audio clock), energies, the monotonic
    arrival time of the block that completed it (NaN for a file), and its ITD in seconds
    (t_left - t_right; NaN when not measured or silent)."""

    t: float
    e_left: float
    e_right: float
    arrival: float
    itd: float = math.nan


class WindowScheduler:
    """Feeds blocks to the estimator and emits the latest window at a fixed rate.

    ``itd_spacing`` (m), when given, makes each emitted window carry its ITD. ``band``:
    the energies' sensing band (:mod:`~auralservo.sensing.preemphasis`), the one taught
    with (:func:`~auralservo.live.teach.teach_from_blocks`).
    """

    def __init__(
        self, rate: float, samplerate: int = SAMPLE_RATE, itd_spacing: float | None = None,
        band: SensingBand = FULL_BAND,
    ) -> None:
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
        self.estimator = StreamingEnergyEstimator(fs=samplerate, hop=1, band=band)
        self._next = float(self.estimator.window_length)
        self.skipped = 0  # scheduled windows superseded by a newer one before use
        if itd_spacing is not None:
            max_itd(itd_spacing)  # a clear error for a bad spacing
        self.itd_spacing = itd_spacing
        self._recent = np.zeros((0, 2))  # the last window and block of audio (ITD only)
        self._fed = 0

    def reset(self) -> None:
        self.estimator.reset()
        self._next = float(self.estimator.window_length)
        self._recent = np.zeros((0, 2))
        self._fed = 0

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
        itd = math.nan
        if self.itd_spacing is not None:
            itd = self._itd(block, None if due is None else due.sample)
        if due is None:
            return None
        return Window(due.sample / self.samplerate, due.e_left, due.e_right, arrival, itd)

    def _itd(self, block: np.ndarray, end: int | None) -> float:
        """Keep the recent audio; the ITD of the window ending at sample ``end``."""
        w = self.estimator.window_length
        block = np.asarray(block, dtype=float)
        self._recent = np.concatenate([self._recent, block])[-(w + len(block)):]
        self._fed += len(block)
        if end is None:
            return math.nan
        stop = len(self._recent) - (self._fed - end)
        if stop - w < 0:
            return math.nan
        segment = self._recent[stop - w : stop]
        if not (np.any(segment[:, 0]) and np.any(segment[:, 1])):
            return math.nan  # a silent channel has no delay
        return gcc_phat_itd(segment, self.samplerate, self.itd_spacing)


class CaptureSource:
    """Windows from a live :class:`~auralservo.sensing.capture.AudioCapture`.

    ``on_audio(block)`` sees every captured (n, 2) block, e.g. to record it to WAV.
    ``itd_spacing`` (m): measure each window's ITD (see :class:`WindowScheduler`).
    """

    live = True

    def __init__(
        self,
        capture: AudioCapture,
        rate: float,
        on_audio: Callable[[np.ndarray], None] | None = None,
        stall_timeout: float = 1.0,
        start_timeout: float = 5.0,
        itd_spacing: float | None = None,
        band: SensingBand = FULL_BAND,
    ) -> None:
        self.capture = capture
        self.scheduler = WindowScheduler(rate, capture.samplerate, itd_spacing, band)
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
    """Windows from a two-channel (or wider) audio file, as fast as they can be computed.

    ``itd_spacing`` (m): measure each window's ITD (see :class:`WindowScheduler`).
    """

    live = False

    def __init__(
        self,
        path: str | Path,
        rate: float,
        channels: tuple[int, int] = (0, 1),
        itd_spacing: float | None = None,
        band: SensingBand = FULL_BAND,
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
        self.scheduler = WindowScheduler(rate, self.samplerate, itd_spacing, band)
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
