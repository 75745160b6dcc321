"""A moving robot hears the level and ILD of a finely updated RIR (issue: motion bias)."""

from __future__ import annotations

import pytest

from auralservo.acoustics.motion_check import motion_bias


@pytest.mark.parametrize(
    ("kind", "speed", "duration"), [("approach", 0.5, 3.0), ("rotation", 1.0, 1.5)]
)
def test_energy_preserving_crossfade_has_no_level_or_ild_bias(kind, speed, duration):
    """At the default speed limits the window level stays within 0.1 dB and the ILD
    within 0.05 dB of a reference that updates the RIR every millisecond.

    The per-window ILD difference spreads by about 0.18 dB when approaching (the two
    renderings fluctuate differently), so the approach averages 58 windows."""
    b = motion_bias(kind, speed, duration=duration)
    assert abs(b.level_bias_db) < 0.1, b.level_db
    assert abs(b.ild_bias_db) < 0.05, b.ild_db


def test_plain_linear_crossfade_loses_level_in_motion():
    """The reference is sensitive: the plain crossfade between RIRs 50 ms apart loses
    level when approaching at 0.5 m/s."""
    b = motion_bias("approach", 0.5, interpolation="linear", duration=1.0)
    assert b.level_bias_db < -0.3, b.level_db


def test_motion_bias_rejects_unknown_motion():
    with pytest.raises(ValueError, match="kind"):
        motion_bias("spin", 1.0)
    with pytest.raises(ValueError, match="speed"):
        motion_bias("approach", -1.0)
