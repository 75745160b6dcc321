"""Live capture from a sound card through sounddevice (PortAudio).

The stream's callback only copies the two chosen channels of each block into a bounded
queue, with the block's arrival time on the monotonic clock; the energies are computed
elsewhere (see :class:`~auralservo.sensing.energies.StreamingEnergyEstimator`).

Lost audio is counted three ways, because PortAudio's overflow flag is known to stay unset
on some hosts (sounddevice issue #64): the flags themselves, blocks dropped because the
queue was full, and the frames received against the frames the monotonic clock says should
have arrived since the first callback. None of these raises; a device that fails raises
:class:`DeviceError` from :meth:`AudioCapture.read` so the caller can stop the robot.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from ..core.paper import FRAME_LENGTH, SAMPLE_RATE

__all__ = [
    "AudioCapture",
    "CaptureBlock",
    "CaptureStats",
    "DeviceError",
    "InputDevice",
    "list_input_devices",
    "rescan_devices",
    "resolve_device",
    "sounddevice_module",
]

log = logging.getLogger(__name__)

#: Frames the clock may run ahead of the frames received before they count as missing:
#: PortAudio delivers in bursts of up to a few host buffers.
CLOCK_SLACK_SECONDS = 0.1


class DeviceError(RuntimeError):
    """The input device cannot be opened, or failed or disappeared while running."""


def sounddevice_module() -> Any:
    """Import sounddevice, or raise :class:`DeviceError` saying how to install PortAudio."""
    try:
        import sounddevice
    except ImportError as exc:  # no wheel, or no libportaudio2 on Linux
        raise DeviceError(
            f"sounddevice is unavailable ({exc}); install it with "
            "`pip install auralservo[live]` and, on Debian/Ubuntu, `apt-get install libportaudio2`"
        ) from None
    return sounddevice


class InputDevice(NamedTuple):
    """An input device as PortAudio lists it."""

    index: int
    name: str
    channels: int
    default_rate: float
    hostapi: str


def rescan_devices() -> None:
    """Make PortAudio list the devices afresh (a device plugged back in, a sound server
    started later). PortAudio enumerates only when initialised, so this re-initialises it;
    call it only while no stream is open."""
    sd = sounddevice_module()
    sd._terminate()
    sd._initialize()


def list_input_devices(rescan: bool = False) -> list[InputDevice]:
    """Every device with at least one input channel (``rescan``: see :func:`rescan_devices`)."""
    sd = sounddevice_module()
    if rescan:
        rescan_devices()
    hostapis = sd.query_hostapis()
    return [
        InputDevice(k, d["name"], int(d["max_input_channels"]), float(d["default_samplerate"]),
                    hostapis[d["hostapi"]]["name"])  # fmt: skip
        for k, d in enumerate(sd.query_devices())
        if d["max_input_channels"] > 0
    ]


def resolve_device(
    device: int | str | None, channels: tuple[int, int], rescan: bool = True
) -> InputDevice:
    """The input device by index, by (part of its) name, or the default one when None.

    Raises :class:`DeviceError` naming ``device`` or ``channels`` when there is no such
    device, the name is ambiguous, or the device has too few channels.
    """
    devices = list_input_devices(rescan=rescan)
    if not devices:
        raise DeviceError("device: no input device found (is a sound server running?)")
    if device is None:
        sd = sounddevice_module()
        default = sd.default.device[0]
        if default is None or default < 0:
            chosen = devices[0]
        else:
            chosen = next((d for d in devices if d.index == default), devices[0])
    elif isinstance(device, int) or (isinstance(device, str) and device.strip().isdigit()):
        index = int(device)
        chosen = next((d for d in devices if d.index == index), None)
        if chosen is None:
            raise DeviceError(
                f"device: no input device with index {index}; inputs are "
                + ", ".join(f"{d.index} ({d.name})" for d in devices)
            )
    else:
        exact = [d for d in devices if d.name == device]
        matches = exact or [d for d in devices if device.lower() in d.name.lower()]
        if not matches:
            raise DeviceError(
                f"device: no input device named {device!r}; inputs are "
                + ", ".join(repr(d.name) for d in devices)
            )
        if len(matches) > 1:
            raise DeviceError(
                f"device: {device!r} matches several inputs: "
                + ", ".join(f"{d.index} ({d.name})" for d in matches)
                + "; give the index"
            )
        chosen = matches[0]
    left, right = channels
    if left == right or min(channels) < 0:
        raise DeviceError(f"channels: left and right must be two distinct indices, got {channels}")
    if max(channels) >= chosen.channels:
        raise DeviceError(
            f"channels: device {chosen.index} ({chosen.name}) has {chosen.channels} input "
            f"channels; channel {max(channels)} does not exist"
        )
    return chosen


class CaptureBlock(NamedTuple):
    """One callback's block: (n, 2) float32 of (left, right), its arrival on the monotonic
    clock, and the index of its first frame in the stream."""

    data: np.ndarray
    arrival: float
    start_frame: int


@dataclass(frozen=True)
class CaptureStats:
    """Lost audio so far, counted three ways, and what was received."""

    blocks: int
    frames: int
    overflow_flags: int  # callbacks with PortAudio's input_overflow set
    dropped_frames: int  # frames of blocks the full queue could not take
    missing_frames: int  # frames the monotonic clock expected that never arrived
    elapsed: float  # seconds since the first callback

    @property
    def lost_frames(self) -> int:
        """The larger of the two frame counts of loss (they can overlap)."""
        return max(self.dropped_frames, self.missing_frames)

    def as_dict(self) -> dict[str, float]:
        return {
            "frames": self.frames,
            "overflow_flags": self.overflow_flags,
            "dropped_frames": self.dropped_frames,
            "missing_frames": self.missing_frames,
        }


class AudioCapture:
    """A running sounddevice ``InputStream`` feeding a bounded queue of two-channel blocks.

    Parameters
    ----------
    device:
        Device index, (part of) its name, or None for the default input.
    channels:
        (left, right) input channel indices; channel 0 is left and 1 right by default.
    samplerate, blocksize:
        The paper's 48 kHz and 256-sample frames by default.
    latency:
        PortAudio latency; ``"low"`` gives the first callback within milliseconds.
    queue_blocks:
        Bound of the queue; a block arriving on a full queue is dropped and counted.
    """

    def __init__(
        self,
        device: int | str | None = None,
        channels: tuple[int, int] = (0, 1),
        samplerate: int = SAMPLE_RATE,
        blocksize: int = FRAME_LENGTH,
        latency: str | float = "low",
        queue_blocks: int = 512,
    ) -> None:
        self.channels = (int(channels[0]), int(channels[1]))
        self._device_spec = device
        self.device = resolve_device(device, self.channels)
        self.samplerate = int(samplerate)
        self.blocksize = int(blocksize)
        self.latency = latency
        self._queue: queue.Queue[CaptureBlock] = queue.Queue(maxsize=queue_blocks)
        self._lock = threading.Lock()
        self._stream: Any = None
        self._failure: str | None = None
        self._reset_counts()

    def _reset_counts(self) -> None:
        self._blocks = 0
        self._frames = 0
        self._overflows = 0
        self._dropped = 0
        self._first_arrival: float | None = None
        self._first_frames = 0

    # -- the stream -------------------------------------------------------------------
    def open(self) -> None:
        """Open and start the stream; raises :class:`DeviceError` if PortAudio refuses."""
        sd = sounddevice_module()
        self.close()
        self._failure = None
        self.device = resolve_device(self._device_spec, self.channels)  # maybe re-plugged
        n_open = max(self.channels) + 1
        pick = list(self.channels)

        def callback(indata: np.ndarray, frames: int, time_info: Any, status: Any) -> None:
            now = time.monotonic()
            start = self._frames
            self._blocks += 1
            self._frames += frames
            if self._first_arrival is None:
                self._first_arrival, self._first_frames = now, frames
            if status.input_overflow:
                self._overflows += 1
            try:
                self._queue.put_nowait(CaptureBlock(indata[:, pick], now, start))
            except queue.Full:
                self._dropped += frames

        def finished() -> None:
            if self._failure is None and self._stream is not None and not self._closing:
                self._failure = "device: the input stream stopped (device gone or failed)"

        self._closing = False
        try:
            self._stream = sd.InputStream(
                device=self.device.index, channels=n_open, samplerate=self.samplerate,
                blocksize=self.blocksize, dtype="float32", latency=self.latency,
                callback=callback, finished_callback=finished,
            )  # fmt: skip
            self._stream.start()
        except Exception as exc:  # PortAudioError, ValueError for bad settings
            self._stream = None
            raise DeviceError(f"device: cannot open {self.device.name!r}: {exc}") from None
        log.info("capture open: %s, latency %.1f ms", self.device.name,
                 1e3 * float(self._stream.latency))  # fmt: skip

    @property
    def stream_latency(self) -> float:
        """PortAudio's reported input latency in seconds (NaN when closed)."""
        return float(self._stream.latency) if self._stream is not None else float("nan")

    def close(self) -> None:
        """Stop and close the stream; safe to call twice."""
        stream, self._stream = self._stream, None
        self._closing = True
        if stream is not None:
            try:
                stream.abort()
                stream.close()
            except Exception as exc:  # a vanished device may refuse even this
                log.warning("closing the input stream: %s", exc)
        while True:
            try:
                self._queue.get_nowait()
            except queue.Empty:
                break
        self._reset_counts()

    def __enter__(self) -> AudioCapture:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- reading ----------------------------------------------------------------------
    def check(self) -> None:
        """Raise :class:`DeviceError` if the stream has failed, stopped or is not open."""
        if self._failure is not None:
            raise DeviceError(self._failure)
        if self._stream is None:
            raise DeviceError("device: the input stream is not open")
        if not self._stream.active:
            self._failure = "device: the input stream is no longer active"
            raise DeviceError(self._failure)

    def read(self, timeout: float) -> CaptureBlock | None:
        """The next block, or None if none arrived within ``timeout`` seconds.

        Raises :class:`DeviceError` when the device has failed.
        """
        try:
            return self._queue.get(timeout=max(timeout, 0.0))
        except queue.Empty:
            self.check()
            return None

    def read_nowait(self) -> CaptureBlock | None:
        try:
            return self._queue.get_nowait()
        except queue.Empty:
            return None

    def stats(self) -> CaptureStats:
        """Lost audio so far (see the module docstring)."""
        first = self._first_arrival
        if first is None:
            return CaptureStats(0, 0, 0, 0, 0, 0.0)
        elapsed = time.monotonic() - first
        expected = self._first_frames + (elapsed - CLOCK_SLACK_SECONDS) * self.samplerate
        missing = max(0, int(expected) - self._frames)
        return CaptureStats(self._blocks, self._frames, self._overflows, self._dropped,
                            missing, elapsed)  # fmt: skip
