"""Energies from microphone audio: eq. (8) over a window, and the paper's streaming framing.

An energy here is the mean square of a channel over the window: the integral of eq. (8)
normalised by the window length, so that it does not depend on how long the window is.
"""

from __future__ import annotations

import math
import operator
from collections import deque
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..core.geometry import MicPair
from ..core.paper import FRAME_LENGTH, FRAMES_PER_WINDOW, SAMPLE_RATE
from .preemphasis import FULL_BAND, BandFilter, SensingBand

__all__ = [
    "AudioInputError",
    "EnergyReading",
    "StreamingEnergyEstimator",
    "frame_energies",
    "PCM_SCALE",
]

_DEFAULT_MICS = MicPair()


class AudioInputError(ValueError):
    """Audio that cannot give energies: wrong shape, dtype or rate, or non-finite samples."""


#: Integer PCM dtypes and their full scale: samples are scaled to [-1, 1).
PCM_SCALE = {np.dtype(np.int16): 1.0 / 32768.0, np.dtype(np.int32): 1.0 / 2.0**31}


def _check_block(block: np.ndarray) -> np.ndarray:
    """The block as float64 samples of shape (n, 2): real floats as they are, int16 and
    int32 PCM scaled to [-1, 1). Energies are summed in float64 whatever the input dtype, so
    that finite float16/float32 blocks neither overflow nor vanish."""
    b = np.asarray(block)
    if b.ndim != 2 or b.shape[1] != 2:
        raise AudioInputError(f"audio block must have shape (n_samples, 2), got {b.shape}")
    if b.shape[0] == 0:
        raise AudioInputError("audio block is empty (0 samples)")
    if b.dtype == np.float64:
        return b
    if b.dtype.kind == "f":
        return b.astype(np.float64)
    scale = PCM_SCALE.get(b.dtype)
    if scale is None:
        raise AudioInputError(
            f"audio block must be real floating point or int16/int32 PCM, got dtype {b.dtype}"
        )
    return b.astype(np.float64) * scale


def _channel_sums(b: np.ndarray) -> tuple[float, float]:
    """Sum of squares per channel of a float64 block; raises on NaN, inf or overflow (an
    O(1) check on the sums)."""
    c0, c1 = b[:, 0], b[:, 1]
    # No np.errstate here: it costs a microsecond on the hot path. NumPy may warn about
    # the overflow just before the AudioInputError below.
    sums = (float(c0 @ c0), float(c1 @ c1))
    bad = [k for k in (0, 1) if not math.isfinite(sums[k])]
    if bad:
        raise AudioInputError(
            f"audio block has non-finite or overflowing samples in channel(s) {bad}"
        )
    return sums


def frame_energies(block: np.ndarray, mics: MicPair | None = None) -> tuple[float, float]:
    """Energies (E_left, E_right) of a block of shape (n_samples, 2), eq. (8).

    Channel order comes from ``mics.left_channel`` (channel 0 is left by default). Silence
    gives (0.0, 0.0), a defined result that the servo turns into a stop. Any real float
    dtype is summed in float64; int16 and int32 PCM are scaled to [-1, 1). Raises
    :class:`AudioInputError` for a wrong shape or dtype and for non-finite samples.
    """
    b = _check_block(block)
    sums = _channel_sums(b)
    left = (mics or _DEFAULT_MICS).left_channel
    n = b.shape[0]
    return sums[left] / n, sums[1 - left] / n


class EnergyReading(NamedTuple):
    """One windowed energy estimate: ``sample`` is the index just past the window's end."""

    sample: int
    e_left: float
    e_right: float


@dataclass
class StreamingEnergyEstimator:
    """The paper's framing (Sec. VI-A): 48 kHz, 256-sample frames, energy over 10 frames.

    Feed blocks of any length with :meth:`update`; a reading is emitted every ``hop``
    complete frames once ``n_frames`` frames have been seen. A rejected block leaves the
    estimator's state untouched, so nothing already received is lost.

    ``band`` (:class:`~auralservo.sensing.preemphasis.SensingBand`): the energies are
    measured on the audio pre-emphasised or high-passed, its filter state carried across
    blocks; the default is the full band (the paper's energies).
    """

    fs: int = SAMPLE_RATE
    frame_length: int = FRAME_LENGTH
    n_frames: int = FRAMES_PER_WINDOW
    hop: int = FRAMES_PER_WINDOW
    mics: MicPair = _DEFAULT_MICS
    band: SensingBand = FULL_BAND

    def __post_init__(self) -> None:
        for name in ("fs", "frame_length", "n_frames", "hop"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value <= 0:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
            setattr(self, name, operator.index(value))  # plain int: numpy ints overflow
        if not isinstance(self.band, SensingBand):
            raise TypeError(f"band must be a SensingBand, got {self.band!r}")
        self._filter = BandFilter(self.band, self.fs) if self.band.enabled else None
        self._frames: deque[tuple[float, float]] = deque(maxlen=self.n_frames)
        self._pending = np.empty((0, 2))
        self._samples_seen = 0
        self._frames_since_reading = 0
        self._latest: EnergyReading | None = None

    @property
    def window_length(self) -> int:
        """Samples in one energy window (2560 with the paper's settings)."""
        return self.frame_length * self.n_frames

    @property
    def latest(self) -> EnergyReading | None:
        """The most recent reading, or None before the first window is full."""
        return self._latest

    def time_of(self, reading: EnergyReading) -> float:
        """Time in seconds, from the first sample fed, of the end of the reading's window."""
        return reading.sample / self.fs

    def reset(self) -> None:
        if self._filter is not None:
            self._filter.reset()
        self._frames.clear()
        self._pending = np.empty((0, 2))
        self._samples_seen = 0
        self._frames_since_reading = 0
        self._latest = None

    def _push_frame(self, left: float, right: float, end: int,
                    readings: list[EnergyReading]) -> None:  # fmt: skip
        """Append one frame's sums; a reading when the window is full and a hop has passed.
        The window's sum is taken afresh over its frames (a running sum would keep the
        rounding error of a loud past and could go negative in the silence after it)."""
        self._frames.append((left, right))
        self._frames_since_reading += 1
        if len(self._frames) == self.n_frames and self._frames_since_reading >= self.hop:
            self._frames_since_reading = 0
            norm = 1.0 / self.window_length
            e_left = sum(f[0] for f in self._frames) * norm
            e_right = sum(f[1] for f in self._frames) * norm
            readings.append(EnergyReading(end, e_left, e_right))

    def update(self, block: np.ndarray, fs: int | None = None) -> list[EnergyReading]:
        """Feed a block of shape (n, 2); returns the readings completed by it (maybe none)."""
        if fs is not None and fs != self.fs:
            raise AudioInputError(f"audio block sampled at {fs} Hz, estimator expects {self.fs} Hz")
        b = _check_block(block)
        _channel_sums(b)  # validate the whole block before any state changes
        if self._filter is not None:
            b, state = self._filter.filtered(b)
            self._filter.keep(state)
        left = self.mics.left_channel
        readings: list[EnergyReading] = []
        if not self._pending.size and b.shape[0] == self.frame_length:
            # The live case: one block is one frame, and its sums are the frame's energies;
            # no copy, no concatenation (summed in float64, as the general path does).
            sl, sr = np.einsum("ij,ij->j", b, b, dtype=np.float64).tolist()
            if left:
                sl, sr = sr, sl
            self._push_frame(sl, sr, self._samples_seen + self.frame_length, readings)
            self._samples_seen += self.frame_length
            if readings:
                self._latest = readings[-1]
            return readings
        data = np.concatenate([self._pending, b]) if self._pending.size else b
        n_complete = data.shape[0] // self.frame_length
        if n_complete:
            frames = data[: n_complete * self.frame_length].reshape(
                n_complete, self.frame_length, 2
            )
            sums = np.einsum("fij,fij->fj", frames, frames, dtype=np.float64)
            start = self._samples_seen - self._pending.shape[0]
            for k in range(n_complete):
                self._push_frame(float(sums[k, left]), float(sums[k, 1 - left]),
                                 start + (k + 1) * self.frame_length, readings)  # fmt: skip
        self._pending = np.array(data[n_complete * self.frame_length :], dtype=np.float64)
        self._samples_seen += b.shape[0]
        if readings:
            self._latest = readings[-1]
        return readings
