"""The localize-then-move baseline, its parts, and every compared method in free field:
converging with the source ahead, and what each does with the source behind."""

from __future__ import annotations

import math

import numpy as np
import pytest

from auralservo.baselines import (
    AstolfiGains,
    LocalizeThenMove,
    PipelineSettings,
    astolfi_command,
    bearing_candidates,
    front_back_from_probe,
    itd_to_sine,
    range_from_energy,
)
from auralservo.core.geometry import MicPair
from auralservo.core.servo import ServoStatus
from auralservo.experiments.methods import METHODS, run_method
from auralservo.experiments.schema import load_scenario
from auralservo.simulation.robot import Unicycle

MICS = MicPair(spacing=0.31, offset=0.30)


# -- the parts --------------------------------------------------------------------------------
def test_the_doa_has_two_candidates_and_a_probe_tells_them_apart():
    assert itd_to_sine(0.31 / 343.0, 0.31) == pytest.approx(1.0)
    assert itd_to_sine(1.0, 0.31) == 1.0  # clipped
    assert math.isnan(itd_to_sine(math.nan, 0.31))
    front, back = bearing_candidates(0.5)
    assert front == pytest.approx(math.pi / 6) and back == pytest.approx(5 * math.pi / 6)
    phi, turn = 0.3, 0.25  # source 17 deg to the right; turn 14 deg counter-clockwise
    in_front, margin = front_back_from_probe(math.sin(phi), math.sin(phi + turn), turn)
    assert in_front and margin > 0.1
    behind, margin = front_back_from_probe(math.sin(phi), math.sin(phi - turn), turn)
    assert not behind and margin > 0.1
    # exactly at endfire a small turn cannot tell: the margin says so
    _, margin = front_back_from_probe(1.0, math.sin(math.pi / 2 - turn), -turn)
    assert margin < 1e-9


def test_ranging_is_inverse_square_against_the_taught_energy():
    assert range_from_energy(4.0, 1.0, 0.8) == pytest.approx(0.4)
    assert range_from_energy(1.0, 1.0, 0.8) == pytest.approx(0.8)
    assert math.isnan(range_from_energy(0.0, 1.0, 0.8))
    with pytest.raises(ValueError, match="taught_energy"):
        range_from_energy(1.0, 0.0, 0.8)


def test_astolfi_gains_must_satisfy_the_stability_condition():
    with pytest.raises(ValueError, match="k_beta"):
        AstolfiGains(0.5, 1.5, 0.3)
    with pytest.raises(ValueError, match="k_alpha"):
        AstolfiGains(0.5, 0.4, -0.3)


@pytest.mark.parametrize("start", [(-2.0, 0.5, 0.0), (-1.5, -1.0, 1.0), (1.0, 2.0, -2.0),
                                   (0.0, -1.5, 2.5)])  # fmt: skip
def test_astolfi_drives_the_unicycle_to_the_goal_pose(start):
    robot, pose, goal = Unicycle(MICS), np.array(start, dtype=float), (0.0, 0.0, 0.0)
    for _ in range(2000):
        u, omega = astolfi_command(tuple(pose), goal, AstolfiGains())
        pose = robot.integrate(pose, (max(min(u, 0.5), -0.5), max(min(omega, 1.0), -1.0)), 0.05)
    assert math.hypot(pose[0], pose[1]) < 0.02
    assert abs(pose[2]) < math.radians(3)


def test_the_pipeline_probes_then_tracks_and_never_commands_nonsense():
    ltm = LocalizeThenMove(MICS, 0.05, 0.8)
    with pytest.raises(RuntimeError, match="desired energy"):
        ltm.step(1.0, 1.0, itd=0.0)
    ltm.teach(left=1.0, right=1.0)
    assert ltm.desired == {"rho": 1.0, "energy": 1.0}
    # no ITD: stop
    assert ltm.step(1.0, 1.0).status is ServoStatus.NO_SIGNAL
    phases = []  # a constant ITD never tells front from back: it probes max_probes times
    for _ in range(80):
        step = ltm.step(0.25, 0.25, itd=2e-4)
        phases.append(ltm.phase)
        assert all(math.isfinite(v) for v in step.command)
        assert abs(step.command.u) <= 0.5 and abs(step.command.omega) <= 1.0
    assert phases[0] == "listen" and "probe" in phases and phases[-1] == "track"
    assert ltm.probes == PipelineSettings().max_probes
    ltm.reset()
    assert ltm.phase == "listen" and ltm.source is None
    with pytest.raises(ValueError, match="probe_steps"):
        PipelineSettings(probe_steps=0)
    with pytest.raises(TypeError, match="mics"):
        LocalizeThenMove("mics", 0.05, 0.8)


# -- every method in free field ---------------------------------------------------------------
def _start(distance: float, bearing_deg: float, heading: float = 0.3) -> list[float]:
    """A pose whose microphone midpoint is ``distance`` from the source at the origin, with
    the source at ``bearing_deg`` (counter-clockwise from forward)."""
    m = distance * np.array([math.cos(heading), math.sin(heading)])
    theta = math.atan2(-m[1], -m[0]) - math.radians(bearing_deg)
    theta = math.atan2(math.sin(theta), math.cos(theta))
    return [m[0] - MICS.offset * math.cos(theta), m[1] - MICS.offset * math.sin(theta), theta]


_FREEFIELD = load_scenario("freefield").with_overrides(duration=40.0)


@pytest.mark.parametrize("method", sorted(METHODS))
def test_each_method_converges_in_free_field_with_the_source_ahead(method):
    for distance, bearing, heading in ((1.5, 0.0, 0.0), (2.5, 40.0, 2.0), (3.0, -60.0, -1.0),
                                       (2.0, 75.0, 4.0)):  # fmt: skip
        scenario = _FREEFIELD.with_overrides(**{"robot.start": _start(distance, bearing, heading)})
        run = run_method(method, scenario)
        assert run.judge().kind == "converged", (method, distance, bearing)
        assert run.judge().time < 30.0


#: With the source behind, in free field, for 60 s: what each method does. Exactly behind,
#: rho = 1 and tau = 0: no servo can tell which way to turn, and every one drives straight
#: away; the pipeline's probe resolves it. (Exactly means exactly: with the heading off by
#: 2e-16 rad the ITD servos turn back after some 30 s.) Ten degrees off, the paper's law (ratio ILD,
#: saturation keeping the direction) still drives away, the others turn back after a
#: detour, the pipeline turns on the spot.
BEHIND = {
    # method: (converges at 180 deg?, converges at 170 deg?, max time s, max detour m)
    "ild+energy": (False, False, None, None),
    "log-ild+energy": (False, True, 15.0, 1.0),
    "itd+energy": (False, True, 30.0, 3.0),
    "log-ild+itd+energy": (False, True, 25.0, 1.5),
    "localize-then-move": (True, True, 10.0, 0.05),
}


@pytest.mark.parametrize("method", sorted(BEHIND))
def test_what_each_method_does_with_the_source_behind(method):
    at_180, at_170, max_time, detour = BEHIND[method]
    scenario = _FREEFIELD.with_overrides(duration=60.0)
    for bearing, expected in ((180.0, at_180), (170.0, at_170), (-170.0, at_170)):
        # exactly behind: midpoint at (2, 0) facing +x, with no rounding to break the symmetry
        start = [2.0 - MICS.offset, 0.0, 0.0] if bearing == 180.0 else _start(2.0, bearing)
        run = run_method(method, scenario.with_overrides(**{"robot.start": start}))
        outcome = run.judge()
        assert (outcome.kind == "converged") is expected, (method, bearing, outcome)
        if expected:
            assert outcome.time < max_time
            assert run.distance.max() < 2.0 + detour
        else:  # it drove away from the source
            assert run.final_distance > 15.0
