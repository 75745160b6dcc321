"""The source behind the robot (issue: beyond the paper, part 2, passive): with the turn
rate clipped on its own instead of scaled down with the forward speed, the paper's passive
recovery works from every start 3-10 degrees off straight behind."""

from __future__ import annotations

import math

import pytest

import auralservo as asv
from auralservo.core.law import Command, VelocityLimits, clip, saturate
from auralservo.experiments.schema import ScenarioError, load_scenario
from auralservo.simulation.driver import simulate, teach_servo
from auralservo.simulation.listeners import FreeFieldListener
from auralservo.simulation.trajectories import Static

PAIRS = {"paper-mics": asv.MicPair(), "other-mics": asv.MicPair(spacing=0.18, offset=-0.12)}
#: The corners and middle of the bar's range (benchmarks/beyond.py runs the full grid).
STARTS = ((3.0, 1.5), (10.0, 3.5), (-3.0, 3.5), (-6.0, 2.5), (-10.0, 1.5))


def behind(distance: float, off_deg: float, mics: asv.MicPair) -> tuple[float, float, float]:
    """A start facing +x with the source at (0, 0), ``off_deg`` off straight behind M."""
    bearing = math.radians(180.0 - off_deg)
    mx, my = -distance * math.cos(bearing), -distance * math.sin(bearing)
    return (mx - mics.offset, my, 0.0)


#: The bar allows 90 s; the worst start of the full grid settles in 15.5 s (the experiment
#: `beyond` runs 90 s), so 40 s keeps the test short and the claim stronger.
DURATION = 40.0


def run_behind(mics: asv.MicPair, distance: float, off_deg: float, saturation: str):
    servo = asv.Servo(mics, saturation=saturation)
    listener = FreeFieldListener()
    teach_servo(servo, listener, Static((0.0, 0.0)), 0.8, rng=0)
    return simulate(servo, listener, Static((0.0, 0.0)), behind(distance, off_deg, mics),
                    duration=DURATION, desired_distance=0.8, rng=1)  # fmt: skip


@pytest.mark.parametrize("pair", sorted(PAIRS))
def test_clipping_recovers_the_source_behind_from_every_start(pair):
    for off, distance in STARTS:
        r = run_behind(PAIRS[pair], distance, off, "clip")
        assert r.converged(), (off, distance, r.final_distance, r.final_bearing_deg)
        assert r.settling_time() < DURATION


@pytest.mark.parametrize("pair", sorted(PAIRS))
def test_the_direction_keeping_saturation_drives_away(pair):
    for off in (3.0, -3.0, 6.0):
        r = run_behind(PAIRS[pair], 3.5, off, "scale")
        assert not r.converged() and r.distance.max() > 15.0


def test_clip_clips_each_input_and_scale_keeps_the_direction():
    limits = VelocityLimits(0.5, 1.0)
    assert clip(2.0, 0.3, limits) == (Command(0.5, 0.3), True)
    assert clip(-2.0, -3.0, limits) == (Command(-0.5, -1.0), True)
    assert clip(0.1, 0.2, limits) == (Command(0.1, 0.2), False)
    scaled, _ = saturate(2.0, 0.3, limits)
    assert scaled.omega == pytest.approx(0.075)  # the turn scaled down with the speed
    assert clip(1e308, -1e308, limits)[0] == Command(0.5, -1.0)


def test_saturation_is_checked_and_part_of_the_servo():
    with pytest.raises(ValueError, match="saturation"):
        asv.Servo(asv.MicPair(), saturation="wrap")
    a, b = asv.Servo(asv.MicPair()), asv.Servo(asv.MicPair(), saturation="clip")
    assert a != b and "saturation='clip'" in repr(b) and a.config.saturation == "scale"
    with pytest.raises(ScenarioError, match="servo.saturation"):
        load_scenario("freefield").with_overrides(**{"servo.saturation": "wrap"})
    assert load_scenario("freefield").with_overrides(**{"servo.saturation": "clip"})[
        "servo"]["saturation"] == "clip"  # fmt: skip
