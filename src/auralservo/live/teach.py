"""Teaching the desired features at the desired pose (Sec. VI-B: E* learned 80 cm in front).

The audio of a few seconds is cut into the paper's windows (eq. 8); rho* and E* are the
ratio and the mean of the summed energies, and their spread is the window-to-window
standard deviation. Silence and clipping are refused: neither gives a usable s*.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable

import numpy as np

from ..core.geometry import MicPair
from ..core.paper import SAMPLE_RATE
from ..sensing.capture import AudioCapture, DeviceError
from ..sensing.energies import StreamingEnergyEstimator
from ..sensing.preemphasis import FULL_BAND, SensingBand
from .desired import DesiredFeatures

__all__ = ["TeachError", "teach_from_blocks", "record_blocks", "SILENCE_ENERGY", "CLIP_LEVEL"]

#: Mean-square energy (full scale = 1) at or below which a channel is silent: -90 dBFS.
SILENCE_ENERGY = 1e-9
#: |sample| at or above this counts as clipped.
CLIP_LEVEL = 0.999
#: Fraction of clipped samples above which the recording is refused.
CLIP_FRACTION = 1e-4


class TeachError(ValueError):
    """The recording cannot give desired features (silence, clipping, too short)."""


def teach_from_blocks(
    blocks: Iterable[np.ndarray],
    samplerate: int = SAMPLE_RATE,
    device: str = "",
    channels: tuple[int, int] = (0, 1),
    mics: MicPair | None = None,
    rho: float | None = None,
    band: SensingBand = FULL_BAND,
) -> DesiredFeatures:
    """rho*, E* and their spread from (n, 2) blocks of (left, right) audio.

    ``rho`` overrides the measured rho* (the paper sets rho* = 1). ``band``: the energies'
    sensing band, the same as the run's (:class:`~auralservo.live.sources.WindowScheduler`).
    Raises
    :class:`TeachError` for silence, clipping, or fewer than two windows.
    """
    est = StreamingEnergyEstimator(fs=samplerate, band=band)
    readings = []
    n = clipped = 0
    for block in blocks:
        b = np.asarray(block, dtype=np.float64)
        readings.extend(est.update(b))
        n += b.shape[0]
        clipped += int(np.count_nonzero(np.abs(b) >= CLIP_LEVEL))
    if len(readings) < 2:
        raise TeachError(
            f"seconds: too short to teach: {n / samplerate:.2f} s of audio gave "
            f"{len(readings)} window(s); record at least {2 * est.window_length / samplerate:.2f} s"
        )
    if clipped > CLIP_FRACTION * 2 * n:
        raise TeachError(
            f"input is clipped: {clipped} of {2 * n} samples at full scale; "
            "lower the input gain or the source level and teach again"
        )
    left = np.array([r.e_left for r in readings])
    right = np.array([r.e_right for r in readings])
    e_left, e_right = float(left.mean()), float(right.mean())
    quiet = [name for name, e in (("left", e_left), ("right", e_right)) if e <= SILENCE_ENERGY]
    if quiet:
        level = 10 * math.log10(max(min(e_left, e_right), 1e-30))
        raise TeachError(
            f"input is silent on the {' and '.join(quiet)} channel(s) ({level:.0f} dBFS); "
            "check the device, the channels and that the source is playing"
        )
    silent = np.count_nonzero((left <= SILENCE_ENERGY) | (right <= SILENCE_ENERGY))
    if silent > 0.1 * len(readings):
        raise TeachError(
            f"input is silent in {silent} of {len(readings)} windows: the source started or "
            "stopped while teaching; keep it playing for the whole recording"
        )
    ok = (left > 0) & (right > 0)
    rho_windows = right[ok] / left[ok]
    energy_windows = 0.5 * (left + right)
    return DesiredFeatures(
        rho=float(e_right / e_left) if rho is None else float(rho),
        energy=0.5 * (e_left + e_right),
        rho_spread=float(rho_windows.std()),
        energy_spread=float(energy_windows.std()),
        windows=len(readings),
        seconds=n / samplerate,
        device=device,
        channels=channels,
        samplerate=samplerate,
        mics=mics or MicPair(),
        preemphasis=band.preemphasis,
        highpass=band.highpass,
        highpass_order=band.order,
    )


def record_blocks(capture: AudioCapture, seconds: float, start_timeout: float = 5.0
                  ) -> list[np.ndarray]:  # fmt: skip
    """``seconds`` of audio from an open capture; raises DeviceError if it stops coming."""
    if not (math.isfinite(seconds) and seconds > 0):
        raise TeachError(f"seconds must be a finite number > 0, got {seconds}")
    need = int(round(seconds * capture.samplerate))
    blocks: list[np.ndarray] = []
    got = 0
    deadline = time.monotonic() + start_timeout + seconds
    while got < need:
        block = capture.read(timeout=max(deadline - time.monotonic(), 0.0))
        if block is None:
            raise DeviceError(
                f"device: only {got / capture.samplerate:.2f} s of {seconds} s arrived in time"
            )
        blocks.append(block.data)
        got += block.data.shape[0]
    return blocks
