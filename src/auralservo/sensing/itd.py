"""The interaural time difference by GCC-PHAT, from the two channels of an audio block.

The ITD is tau = t_left - t_right, the delay of the left microphone behind the right one
(M1 is the right microphone, DESIGN 2): a source on the right gives tau > 0, as it gives
rho > 1. GCC-PHAT whitens the cross-spectrum X_left conj(X_right) so that only its phase is
left; its inverse transform peaks at the delay. The peak is searched only in the physical
range |tau| <= d / c, on a correlation interpolated by zero padding (``interp`` points per
sample) and refined by a parabola through the peak and its neighbours, so the estimate has
sub-sample resolution. A block without energy in one channel has no ITD (NaN).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import scipy.fft

from ..core.interaction import SPEED_OF_SOUND

__all__ = ["max_itd", "gcc_phat", "gcc_phat_itd", "ITDEstimator"]

#: Cross-spectrum bins below this fraction of the largest one count as empty: they are
#: left out of the whitening (their phase is noise).
_FLOOR = 1e-12


def max_itd(spacing: float, c: float = SPEED_OF_SOUND) -> float:
    """d / c, the largest ITD a pair ``spacing`` metres apart can measure, in seconds."""
    if not (math.isfinite(spacing) and spacing > 0):
        raise ValueError(f"spacing must be finite and > 0, got {spacing}")
    if not (math.isfinite(c) and c > 0):
        raise ValueError(f"c must be finite and > 0, got {c}")
    return spacing / c


def _channels(block: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    a = np.asarray(block, dtype=float)
    if a.ndim != 2 or a.shape[1] != 2 or a.shape[0] < 8:
        raise ValueError(f"block must have shape (n_samples >= 8, 2), got {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError("block must hold finite samples")
    return a[:, 0], a[:, 1]


def gcc_phat(
    block: np.ndarray, fs: float, max_lag: float, interp: int = 4
) -> tuple[np.ndarray, np.ndarray]:
    """The GCC-PHAT correlation of (left, right) for lags within +-``max_lag`` seconds.

    Returns (lags in seconds, correlation); the lags step by 1 / (fs * interp). A peak at a
    positive lag means the left channel lags the right one.
    """
    if not (math.isfinite(fs) and fs > 0):
        raise ValueError(f"fs must be finite and > 0, got {fs}")
    if isinstance(interp, bool) or int(interp) != interp or interp < 1:
        raise ValueError(f"interp must be an integer >= 1, got {interp!r}")
    left, right = _channels(block)
    n = len(left)
    nfft = scipy.fft.next_fast_len(2 * n, real=True)
    cross = scipy.fft.rfft(left, nfft) * np.conj(scipy.fft.rfft(right, nfft))
    mag = np.abs(cross)
    top = mag.max()
    if not top > 0:
        return np.zeros(1), np.zeros(1)
    keep = mag > _FLOOR * top
    white = np.where(keep, cross / np.where(keep, mag, 1.0), 0.0)
    m = int(interp) * nfft
    corr = scipy.fft.irfft(white, m)
    k = min(int(math.ceil(max_lag * fs * interp)) + 1, m // 2 - 1)
    lags = np.arange(-k, k + 1)
    return lags / (fs * interp), corr[lags]  # negative indices wrap: the negative lags


def gcc_phat_itd(
    block: np.ndarray,
    fs: float,
    spacing: float,
    *,
    c: float = SPEED_OF_SOUND,
    interp: int = 4,
) -> float:
    """tau = t_left - t_right in seconds by GCC-PHAT, within |tau| <= d / c; NaN if silent.

    ``block`` is (n_samples, 2), channel 0 left. Sub-sample resolution: the correlation is
    interpolated ``interp`` times by zero padding, then a parabola is fitted through its
    peak. The result is clipped into the valid range [-d / c, d / c].
    """
    limit = max_itd(spacing, c)
    lags, corr = gcc_phat(block, fs, limit, interp)
    if len(corr) < 3 or not np.any(corr):
        return math.nan
    i = int(np.argmax(corr))
    step = lags[1] - lags[0]
    shift = 0.0
    if 0 < i < len(corr) - 1:
        y0, y1, y2 = corr[i - 1], corr[i], corr[i + 1]
        den = y0 - 2.0 * y1 + y2
        if den < 0:
            shift = 0.5 * (y0 - y2) / den
    tau = float(lags[i] + shift * step)
    return min(max(tau, -limit), limit)


class ITDEstimator:
    """GCC-PHAT over the last ``window`` samples of a stream of audio blocks.

    :meth:`update` appends a block (n, 2) and returns the ITD of the latest full window
    (NaN until a window is full), the same window the energy estimator reads.
    """

    def __init__(self, fs: float, spacing: float, window: int, *, c: float = SPEED_OF_SOUND,
                 interp: int = 4) -> None:  # fmt: skip
        if isinstance(window, bool) or int(window) != window or window < 8:
            raise ValueError(f"window must be an integer >= 8 samples, got {window!r}")
        max_itd(spacing, c)
        self.fs, self.spacing, self.window = fs, spacing, int(window)
        self.c, self.interp = c, interp
        self._buf = np.zeros((0, 2))
        self.latest = math.nan

    def reset(self) -> None:
        self._buf = np.zeros((0, 2))
        self.latest = math.nan

    def update(self, block: np.ndarray | Sequence[Sequence[float]]) -> float:
        a = np.asarray(block, dtype=float)
        if a.ndim != 2 or a.shape[1] != 2:
            raise ValueError(f"block must have shape (n_samples, 2), got {a.shape}")
        self._buf = np.concatenate([self._buf, a])[-self.window :]
        if len(self._buf) < self.window:
            self.latest = math.nan
        else:
            self.latest = gcc_phat_itd(self._buf, self.fs, self.spacing, c=self.c,
                                       interp=self.interp)  # fmt: skip
        return self.latest
