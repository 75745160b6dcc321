"""The ITD the energy engine gives: the direct path's time difference plus a fluctuation model.

The energy engine renders no waveform, so it cannot run GCC-PHAT. What GCC-PHAT returns on
a window depends, to first order, on how much of the window's energy came by the direct
path. :func:`geometric_itd` is the direct path's tau = t_left - t_right (DESIGN 2 sign:
tau > 0 for a source on the right). :class:`ITDFluctuation` draws the estimate around it
from the direct-to-rest ratio q = E_direct / (E_total - E_direct), the rest being
reflections, the diffuse tail and noise:

- with probability ``p_out = |sin phi| / (1 + (q / q_half)^slope)``, phi the direct
  path's bearing (sin phi = tau c / d), the peak belongs to a reflection or to noise, and
  the estimate is uniform over the valid range [-d/c, d/c];
- otherwise it is the direct path's tau plus Gaussian jitter of standard deviation
  ``jitter / sqrt(q)`` (seconds), clipped into the valid range.

The constants are fitted to the signal engine's GCC-PHAT (:mod:`auralservo.sensing.itd`)
in the 8 x 6 x 3 m room of Fig. 5 at RT60 0.3-0.88 s, 1-3 m, bearings 0-80 degrees, with
the loudspeaker and with an omnidirectional source;
``benchmarks/validate_itd_model.py`` prints the comparison pose by pose, and a test checks
it at two poses. What it does not capture: the signal engine's outliers are not uniform
but sit at the ITD of a strong reflection (a side wall's image, some 300-500 us away), and
the signal engine never gave one with the source straight ahead (its strongest
reflections, floor and ceiling, share its ITD), hence the factor |sin phi|. Their rate
varies from pose to pose by more than the model says (0 to 0.7 at the same q); the model
matches it averaged over bearings within about a factor of two, not where they fall.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..core.interaction import SPEED_OF_SOUND

__all__ = ["geometric_itd", "direct_energies", "ITDFluctuation"]


def geometric_itd(mics_xyz: np.ndarray, source_xyz: np.ndarray, c: float = SPEED_OF_SOUND
                  ) -> float:  # fmt: skip
    """tau = (|S - M_left| - |S - M_right|) / c, seconds, for world positions (3-D)."""
    m = np.asarray(mics_xyz, dtype=float)
    s = np.asarray(source_xyz, dtype=float)
    if m.shape != (2, 3) or s.shape != (3,):
        raise ValueError(f"mics_xyz must be (2, 3) and source_xyz (3,), got {m.shape}, {s.shape}")
    left = math.dist(m[0], s)
    right = math.dist(m[1], s)
    return (left - right) / c


def direct_energies(
    mics_xyz: np.ndarray, source_xyz: np.ndarray, power: float, gain: np.ndarray
) -> np.ndarray:
    """Direct-path window energies (left, right): power * D^2 / l^2, as the engines scale it."""
    d2 = np.sum((np.asarray(mics_xyz, dtype=float) - np.asarray(source_xyz, dtype=float)) ** 2,
                axis=1)  # fmt: skip
    return power * np.asarray(gain, dtype=float) ** 2 / d2


@dataclass(frozen=True)
class ITDFluctuation:
    """GCC-PHAT's error on one window as a function of the direct-to-rest ratio q.

    ``jitter``: standard deviation (s) of the in-peak error at q = 1; ``q_half``: the q at
    which half the windows are outliers; ``slope``: how fast outliers vanish with q.
    """

    jitter: float = 2e-6
    q_half: float = 0.075
    slope: float = 1.5

    def __post_init__(self) -> None:
        for name in ("jitter", "q_half", "slope"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be finite and > 0, got {v}")

    def outlier_probability(self, q: float, sine: float = 1.0) -> float:
        """p_out = |sine| / (1 + (q / q_half)^slope); |sine| at q = 0."""
        if not q > 0:
            return abs(sine)
        return abs(sine) / (1.0 + (q / self.q_half) ** self.slope)

    def spread(self, q: float) -> float:
        """Standard deviation (s) of the in-peak error at q."""
        return math.inf if not q > 0 else self.jitter / math.sqrt(q)

    def sample(self, tau: float, q: float, limit: float, rng: np.random.Generator) -> float:
        """One window's estimate around the direct path's ``tau``, within +-``limit``."""
        if not (math.isfinite(limit) and limit > 0):
            raise ValueError(f"limit must be finite and > 0, got {limit}")
        u, z = rng.random(), rng.standard_normal()
        if u < self.outlier_probability(q, min(abs(tau) / limit, 1.0)):
            return float(rng.uniform(-limit, limit))
        return min(max(tau + self.spread(q) * z, -limit), limit)
