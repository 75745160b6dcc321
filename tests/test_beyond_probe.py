"""The source behind, actively (issue: beyond the paper, part 2, active): a short rotation
whose effect on the ILD tells front from back, then a turn before driving."""

from __future__ import annotations

import copy
import math
import pickle

import numpy as np
import pytest

import auralservo as asv
from auralservo.core.frontback import FrontBackProbe
from auralservo.experiments.build import mics_of, run_scenario
from auralservo.experiments.schema import ScenarioError, load_scenario
from auralservo.simulation.robot import Unicycle

SOURCE = (4.0, 3.0)
ROOM = (8.0, 6.0)
OTHER_MICS = {"robot.mics.spacing": 0.18, "robot.mics.offset": -0.12}
#: Facing away, 1-2 m from the source; the nearer a wall, the harder (benchmarks/beyond.py
#: runs the whole grid of 72 starts).
STARTS = ((90, 2.0, 180.0), (270, 1.5, 150.0), (0, 2.0, 210.0), (135, 1.0, 180.0),
          (225, 2.0, 150.0), (45, 1.5, 210.0))  # fmt: skip


def facing_away(direction_deg: float, distance: float, bearing_deg: float, mics: asv.MicPair):
    """Pose with M ``distance`` from the source in ``direction_deg``, the source at
    ``bearing_deg`` from the heading."""
    mx = SOURCE[0] + distance * math.cos(math.radians(direction_deg))
    my = SOURCE[1] + distance * math.sin(math.radians(direction_deg))
    th = math.atan2(SOURCE[1] - my, SOURCE[0] - mx) - math.radians(bearing_deg)
    th = math.atan2(math.sin(th), math.cos(th))
    return [mx - mics.offset * math.cos(th), my - mics.offset * math.sin(th), th]


def room(rt60: float, probe: bool, **overrides):
    return load_scenario("paper-positioning").with_overrides(
        engine="energy", duration=60.0,
        **{"environment.zones": [{"name": "room", "size": [8.0, 6.0, 3.0], "rt60": rt60}],
           "source.directivity": {"kind": "omni"}, "acoustics.snr_db": 20.0,
           "source.trajectory": {"kind": "static", "position": list(SOURCE), "heading": 0.0},
           "servo.frontback.enabled": probe, **overrides},
    )  # fmt: skip


def wall_clearance(result, mics: asv.MicPair) -> float:
    """The closest that the wheel axis or a microphone came to a wall, m."""
    robot = Unicycle(mics)
    m = np.array([robot.microphones_xyz(p)[:, :2] for p in result.pose])
    points = np.concatenate([result.pose[:, None, :2], m], axis=1).reshape(-1, 2)
    return float(np.min(np.minimum(points, np.array(ROOM) - points)))


def outcomes(rt60: float, probe: bool, mics_overrides: dict) -> list[bool]:
    sc = room(rt60, probe, **mics_overrides)
    mics = mics_of(sc)
    out = []
    for start in STARTS:
        r = run_scenario(sc.with_overrides(**{"robot.start": facing_away(*start, mics)}))
        out.append(bool(r.converged() and wall_clearance(r, mics) >= 0.3))
    return out


@pytest.mark.parametrize("rt60", [0.3, 0.58])
@pytest.mark.parametrize("mics", [{}, OTHER_MICS], ids=["paper-mics", "other-mics"])
def test_the_probe_turns_to_the_source_behind_and_converges_clear_of_the_walls(rt60, mics):
    assert all(outcomes(rt60, True, mics))


@pytest.mark.parametrize("mics", [{}, OTHER_MICS], ids=["paper-mics", "other-mics"])
def test_without_the_probe_the_detour_ends_against_a_wall(mics):
    assert sum(outcomes(0.58, False, mics)) <= 1


def _probing(**kw) -> asv.Servo:
    servo = asv.Servo(asv.MicPair(), frontback=FrontBackProbe(**kw))
    servo.set_desired(rho=1.0, energy=1.0)
    return servo


def _ild(bearing: float) -> tuple[float, float]:
    """Energies with ln rho = -0.5 sin(bearing) (the nearer microphone is louder)."""
    rho = math.exp(-0.5 * math.sin(bearing))
    return 1.0, rho


def _drive(servo: asv.Servo, bearing: float, steps: int = 200):
    """Rotate a synthetic source's bearing by the commands, as a robot on the spot would."""
    statuses = []
    for _ in range(steps):
        left, right = _ild(bearing)
        step = servo.step(left=left, right=right)
        statuses.append(step.status)
        if step.status is not asv.ServoStatus.PROBING:
            return bearing, statuses
        bearing -= step.command.omega * 0.05
    return bearing, statuses


@pytest.mark.parametrize("bearing_deg", [150.0, 175.0, 180.0, -170.0, -150.0])
def test_a_source_behind_is_turned_to_before_the_law_drives(bearing_deg):
    servo = _probing()
    bearing, statuses = _drive(servo, math.radians(bearing_deg))
    assert servo._fb.decided == "behind"  # type: ignore[union-attr]
    assert abs(math.degrees(math.atan2(math.sin(bearing), math.cos(bearing)))) < 90.0
    assert statuses[0] is asv.ServoStatus.PROBING


@pytest.mark.parametrize("bearing_deg", [0.0, 30.0, -30.0, 10.0])
def test_a_source_in_front_is_left_to_the_law_after_the_probe(bearing_deg):
    servo = _probing()
    _drive(servo, math.radians(bearing_deg))
    assert servo._fb.decided == "front" and servo._fb.phase == "servo"  # type: ignore[union-attr]


def test_the_probe_is_honest_state_of_the_servo():
    servo, fresh = _probing(), _probing()
    assert servo == fresh and "frontback_state=" in repr(servo)
    for _ in range(5):
        servo.step(left=1.0, right=0.9)
    assert servo != fresh
    for clone in (copy.copy, copy.deepcopy, lambda s: pickle.loads(pickle.dumps(s))):
        twin = clone(servo)
        assert twin == servo
        assert twin.step(left=1.0, right=0.8) == servo.step(left=1.0, right=0.8)
    servo.reset()
    assert servo == fresh
    cmd = servo.command(left=1e-300, right=1e300)
    assert math.isfinite(cmd.u) and math.isfinite(cmd.omega)


def test_the_probe_configuration_is_checked():
    for bad in ({"rate": 0.0}, {"duration": 0.05}, {"turn": 7.0}, {"settle": -1}):
        with pytest.raises(ValueError):
            FrontBackProbe(**bad)
    with pytest.raises(TypeError, match="frontback"):
        asv.Servo(asv.MicPair(), frontback=True)  # type: ignore[arg-type]
    with pytest.raises(ScenarioError, match="servo.frontback"):
        run_scenario(room(0.3, True, **{"servo.frontback.duration": 0.05}))


def test_reprobe_probes_again_when_the_energy_falls():
    probe = FrontBackProbe(period=0.05, duration=0.5, settle=1, reprobe=True, fall_db=3.0)
    state = probe.start()
    steps = [state.step(probe, 1.0 + 0.01 * k, 1.0, 1.0) for k in range(14)]
    assert steps[0] is not None and steps[-1] is None and state.probes == 1  # probed: front
    assert state.step(probe, 1.0, 0.8, 1.0) is None  # -1 dB: still servoing
    assert state.step(probe, 1.0, 0.4, 1.0) is not None  # -4 dB: probing again
    assert state.probes == 2 and state.phase == "probe"


@pytest.mark.parametrize("reprobe", [False, True])
def test_reprobe_recovers_a_source_that_walks_past(reprobe):
    """The 8 x 6 m room: a source walking past the robot at 0.4 m/s ends behind it. After
    the start's probe the law alone (other mics) drives into a wall (3 seeds of 3, README);
    probing again when the energy falls by 3 dB turns it round (3 of 3)."""
    from auralservo.experiments.beyond import OTHER_MICS as OTHER
    from auralservo.experiments.beyond import passing, wall_clearance

    sc = passing(0.4, OTHER, 2, reprobe)
    r = run_scenario(sc)
    if reprobe:
        assert r.end_reason == "timeout" and wall_clearance(r, sc) > 0.3
        assert np.mean(np.abs(r.distance[r.t >= 20.0] - 0.8)) < 0.4
    else:
        assert r.end_reason == "collision"
