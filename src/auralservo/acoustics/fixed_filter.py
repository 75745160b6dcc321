"""A long fixed FIR applied to a known signal, computed ahead in large chunks.

The signal engine's diffuse tail (tens of thousands of taps) never changes within an
episode and the source signal is known in advance, so the tail's output does not need one
FFT convolution per control step: :class:`ChunkedFilter` convolves the signal with the
FIR once per chunk of about four tail lengths (FFT overlap-save over the signal's
history, the same sum as a per-block convolution up to rounding) and serves each block
from the chunk.  Per step this costs a fraction of the per-block convolution it replaces.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import scipy.fft as sfft

__all__ = ["ChunkedFilter", "MIN_FFT"]

#: Smallest FFT length of a chunk (samples).
MIN_FFT = 1 << 16


class ChunkedFilter:
    """Samples of ``segment`` through fixed FIRs ``h (k, L)``, served by chunks.

    ``segment(a, b)`` returns the signal's samples ``[a, b)`` (looped or zero-padded, any
    integers).  A chunk covers ``chunk`` output samples: one FFT of the signal segment it
    needs and one inverse FFT per FIR, of length ``nf = next_fast_len(max(4 L, MIN_FFT))``.
    """

    def __init__(self, segment: Callable[[int, int], np.ndarray], h: np.ndarray):
        h = np.atleast_2d(np.asarray(h, dtype=np.float64))
        if h.ndim != 2 or h.shape[1] == 0:
            raise ValueError(f"h must be a non-empty (k, L) array of FIRs, got shape {h.shape}")
        self._segment = segment
        self.n_taps = int(h.shape[1])
        self.nf = sfft.next_fast_len(max(4 * self.n_taps, MIN_FFT), real=True)
        self.chunk = self.nf - self.n_taps + 1
        self._spectra = sfft.rfft(h, self.nf, axis=1)
        self._index: int | None = None
        self._out = np.zeros((h.shape[0], 0))

    def _compute(self, index: int) -> None:
        start = index * self.chunk
        L = self.n_taps
        x = sfft.rfft(self._segment(start - L + 1, start + self.chunk), self.nf)
        y = sfft.irfft(x[None, :] * self._spectra, self.nf, axis=1)
        self._out = y[:, L - 1 : L - 1 + self.chunk]
        self._index = index

    def block(self, i0: int, n: int) -> np.ndarray:
        """Output samples ``[i0, i0 + n)``, ``(k, n)``."""
        out = np.empty((self._spectra.shape[0], n))
        pos, end = i0, i0 + n
        while pos < end:
            index = pos // self.chunk
            if index != self._index:
                self._compute(index)
            a = pos - index * self.chunk
            b = min(self.chunk, a + end - pos)
            out[:, pos - i0 : pos - i0 + b - a] = self._out[:, a:b]
            pos += b - a
        return out
