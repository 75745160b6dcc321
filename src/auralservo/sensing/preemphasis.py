"""The sensing band: a pre-emphasis or a high-pass applied to the audio before eq. (8).

Voiced speech puts most of its energy in a few harmonics below 1 kHz. In a room each
frequency's level at a microphone depends on how the reflections interfere there, so the
ILD of a window of voiced speech depends on which harmonics the vowel holds; over a
broadband signal (white noise) these per-frequency deviations average out. The standard
speech front-end, first-order pre-emphasis y[n] = x[n] - a x[n-1] (a about 0.95-0.97), or a
Butterworth high-pass, weighs the energy towards the many harmonics and fricatives above,
so that each window's energies hold more independent frequencies.

:class:`SensingBand` is the configuration (``preemphasis`` a, ``highpass`` cut-off in Hz,
``order``); :class:`BandFilter` runs it on a stream of two-channel blocks, its state
carried across blocks (``scipy.signal.sosfilt`` with ``zi``), so that a stream cut into
blocks of any length gives the same samples as the whole signal filtered at once. It is
applied by :class:`~auralservo.sensing.energies.StreamingEnergyEstimator`, the one
estimator that teaching and the run use, in simulation and live alike.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.signal import butter, sosfilt

__all__ = ["SensingBand", "BandFilter", "FULL_BAND"]


def _real(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise TypeError(f"{name} must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return value


@dataclass(frozen=True)
class SensingBand:
    """What the energies are measured over: ``preemphasis`` a in [0, 1) (0: none), then a
    Butterworth high-pass of ``order`` at ``highpass`` Hz (0: none). Both 0: the full band
    (the paper's energies, unchanged)."""

    preemphasis: float = 0.0
    highpass: float = 0.0
    order: int = 2

    def __post_init__(self) -> None:
        a = _real("preemphasis", self.preemphasis)
        if not 0.0 <= a < 1.0:
            raise ValueError(f"preemphasis must lie in [0, 1) (0: off), got {self.preemphasis!r}")
        fc = _real("highpass", self.highpass)
        if fc < 0.0:
            raise ValueError(f"highpass must be >= 0 Hz (0: off), got {self.highpass!r}")
        order = self.order
        if isinstance(order, bool) or not isinstance(order, int | np.integer) or not (
            1 <= order <= 8
        ):  # fmt: skip
            raise ValueError(f"highpass order must be an integer in [1, 8], got {order!r}")
        object.__setattr__(self, "preemphasis", a)
        object.__setattr__(self, "highpass", fc)
        object.__setattr__(self, "order", int(order))

    @property
    def enabled(self) -> bool:
        return self.preemphasis > 0.0 or self.highpass > 0.0

    def sos(self, fs: int) -> np.ndarray | None:
        """Second-order sections of the band at ``fs`` Hz; None for the full band. Raises
        ValueError when the high-pass cut-off is not below the Nyquist frequency."""
        sections = []
        if self.preemphasis > 0.0:
            sections.append([1.0, -self.preemphasis, 0.0, 1.0, 0.0, 0.0])
        if self.highpass > 0.0:
            if self.highpass >= 0.5 * fs:
                raise ValueError(
                    f"highpass ({self.highpass:g} Hz) must lie below the Nyquist frequency "
                    f"({0.5 * fs:g} Hz)"
                )
            sections.extend(butter(self.order, self.highpass, "highpass", fs=fs,
                                   output="sos").tolist())  # fmt: skip
        return np.array(sections) if sections else None


#: The paper's energies: no filter.
FULL_BAND = SensingBand()


class BandFilter:
    """A :class:`SensingBand` run on a stream of (n, 2) float64 blocks, state carried."""

    def __init__(self, band: SensingBand, fs: int) -> None:
        sos = band.sos(fs)
        if sos is None:
            raise ValueError("BandFilter needs a sensing band with preemphasis or highpass on")
        self.band, self.fs, self._sos = band, fs, sos
        self._zi = np.zeros((sos.shape[0], 2, 2))

    def reset(self) -> None:
        self._zi = np.zeros_like(self._zi)

    def filtered(self, block: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The block filtered, and the state after it (not yet kept: :meth:`keep`)."""
        return sosfilt(self._sos, block, axis=0, zi=self._zi)

    def keep(self, state: np.ndarray) -> None:
        """Keep the state after a block whose readings were taken."""
        self._zi = state
