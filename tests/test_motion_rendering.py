"""The motion check: a moving robot against a finely updated RIR."""

from __future__ import annotations

import pytest

from auralservo.acoustics.motion_check import motion_bias

# The bars themselves (0.5 m/s and 1 rad/s: level bias < 0.1 dB, ILD bias < 0.05 dB) are
# asserted by tests/test_validate.py through ``auralservo validate --quick``.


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
