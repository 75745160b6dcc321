"""Direction of arrival from the ITD of two microphones, and its front/back ambiguity.

With the far-field model tau = (d / c) sin(phi), phi is the source's bearing measured from
forward towards the right microphone (clockwise seen from above; tau > 0 on the right, see
:func:`~auralservo.core.interaction.itd_from_geometry`). Two microphones cannot tell phi
from pi - phi: the source in front or its mirror behind the baseline give the same ITD.
A real system resolves this by moving: turned counter-clockwise by delta, a source in front
appears at phi + delta, one behind at phi - delta (:func:`front_back_from_probe`).
"""

from __future__ import annotations

import math

from ..core.interaction import SPEED_OF_SOUND

__all__ = ["itd_to_sine", "bearing_candidates", "front_back_from_probe", "wrap"]


def wrap(angle: float) -> float:
    """``angle`` wrapped into (-pi, pi]."""
    return math.atan2(math.sin(angle), math.cos(angle))


def itd_to_sine(itd: float, spacing: float, c: float = SPEED_OF_SOUND) -> float:
    """sin(phi) = c tau / d, clipped into [-1, 1]; NaN for a NaN ITD."""
    if not (math.isfinite(spacing) and spacing > 0):
        raise ValueError(f"spacing must be finite and > 0, got {spacing}")
    if itd != itd:
        return math.nan
    return min(max(c * itd / spacing, -1.0), 1.0)


def bearing_candidates(sine: float) -> tuple[float, float]:
    """The two clockwise bearings with this sine: (front, back), in (-pi, pi]."""
    front = math.asin(sine)
    return front, wrap(math.pi - front)


def front_back_from_probe(sine_before: float, sine_after: float, turned: float
                          ) -> tuple[bool, float]:  # fmt: skip
    """Whether the source is in front, from the sines before and after turning ``turned``
    radians counter-clockwise in place; and the margin of the decision (the gap between the
    two hypotheses' predictions less the distance to the nearer one; <= 0: undecided).
    """
    phi = math.asin(sine_before)
    pred_front = math.sin(phi + turned)
    pred_back = math.sin(phi - turned)
    err_front, err_back = abs(sine_after - pred_front), abs(sine_after - pred_back)
    margin = abs(pred_front - pred_back) - 2.0 * min(err_front, err_back)
    return err_front <= err_back, margin
