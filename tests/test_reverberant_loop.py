"""The closed loop in the paper's reverberant room, through the acoustic engines."""

import math

import numpy as np
import pytest

from auralservo.experiments.build import (
    _teach_geometry,
    build_listener,
    build_source,
    noise_powers,
    run_scenario,
)
from auralservo.experiments.schema import load_scenario
from auralservo.sensing.energies import frame_energies

SOURCE = np.array([1.5, 3.0])  # the loudspeaker of the paper-positioning scenario, facing +x


def start_in_front(distance, off_axis_deg, bearing_deg):
    """Robot pose: midpoint ``distance`` from the source, ``off_axis_deg`` off the
    loudspeaker axis, seeing the source at ``bearing_deg`` from its heading."""
    phi = math.radians(off_axis_deg)
    m = SOURCE + distance * np.array([math.cos(phi), math.sin(phi)])
    theta = math.atan2(*(SOURCE - m)[::-1]) - math.radians(bearing_deg)
    r = m - 0.3 * np.array([math.cos(theta), math.sin(theta)])
    return [float(r[0]), float(r[1]), float(theta)]


def run(engine, start, duration=45.0, **overrides):
    sc = load_scenario("paper-positioning").with_overrides(
        engine=engine, duration=duration, **{"robot.start": start}, **overrides
    )
    return run_scenario(sc)


def settled(result, seconds=2.0):
    last = result.t >= result.t[-1] - seconds
    return np.median(result.distance[last]), np.median(result.bearing_deg[last])


OMNI = {"source.directivity": {"kind": "omni"}}


@pytest.mark.parametrize(
    ("engine", "distance", "off_axis", "bearing"),
    [
        ("energy", 1.5, 25.0, 40.0),
        ("energy", 2.5, -25.0, -40.0),
        ("energy", 3.0, 0.0, 20.0),
        ("energy", 2.0, 10.0, -60.0),
        ("signal", 2.5, 25.0, 40.0),
        ("signal", 3.0, 0.0, -20.0),
    ],
)
def test_combined_task_converges_in_the_reverberant_room_with_the_source_in_front(
    engine, distance, off_axis, bearing
):
    """RT60 0.58 s, 20 dB SNR at the desired pose, an omnidirectional source."""
    result = run(engine, start_in_front(distance, off_axis, bearing), **OMNI)
    d, b = settled(result)
    assert "collision_time" not in result.metadata
    assert abs(d - 0.8) < 0.05 * 0.8, result.summary()
    assert abs(b) < 3.0, result.summary()
    assert result.features_converged(tol=0.1)


@pytest.mark.parametrize("engine", ["energy", "signal"])
def test_directional_loudspeaker_shapes_the_admissible_poses(engine):
    """Sec. VI-B: with the directional loudspeaker the features still converge, from off
    the loudspeaker's axis, but to a pose that does not face it."""
    result = run(engine, start_in_front(2.5, 25.0, 40.0))
    d, b = settled(result)
    assert result.features_converged(tol=0.1)
    assert abs(d - 0.8) < 0.15 * 0.8
    assert abs(b) > 5.0  # the ILD balances off the bisector
    assert "collision_time" not in result.metadata


def test_on_axis_start_with_the_loudspeaker_converges():
    result = run("signal", start_in_front(3.0, 0.0, 0.0))
    d, b = settled(result)
    assert abs(d - 0.8) < 0.05 * 0.8 and abs(b) < 3.0, result.summary()


@pytest.mark.parametrize("bearing", [150.0, 180.0])
def test_source_behind_drives_the_robot_into_a_wall(bearing):
    """A known failure (DESIGN.md, front/back): in free field the robot recovers after a
    long detour; in the 8 x 6 m room the detour ends against a wall and the run stops."""
    result = run("energy", start_in_front(2.0, 10.0, bearing), **OMNI)
    assert result.metadata["collision_time"] < 30.0
    assert not result.converged()


def test_same_seed_same_run_with_the_signal_engine():
    start = start_in_front(2.0, 10.0, 20.0)
    a = run("signal", start, duration=3.0)
    b = run("signal", start, duration=3.0)
    c = run("signal", start, duration=3.0, seed=2)
    assert np.array_equal(a.e_left, b.e_left) and np.array_equal(a.pose, b.pose)
    assert not np.array_equal(a.e_left, c.e_left)


def test_signal_listener_runs_the_live_estimator_on_the_rendered_audio():
    """Each reading is the streaming estimator's, on exactly the audio the engine renders:
    replaying the same engine (same seed) into an independent estimator gives it again."""
    sc = load_scenario("paper-positioning")
    source = build_source(sc)
    listener = build_listener(sc, source, noise_powers(sc, source), duration=2.0)
    mics = np.array([[3.0, 3.15, 0.4], [3.0, 2.85, 0.4]])
    src = np.array([1.5, 3.0, 0.4])
    listener.reset(np.random.default_rng(0))
    heard = [listener.hear(0.05 * k, mics, src, 0.0) for k in range(4)]

    replay = build_listener(sc, source, noise_powers(sc, source), duration=2.0)
    replay.reset(np.random.default_rng(0))
    engine = replay.engine
    blocks = [engine.render(0.0, 2400 + 2560, src, 0.0, mics)]  # first call: one extra window
    t0 = (2400 + 2560) / 48000
    for _ in range(3):
        blocks.append(engine.render(t0, 2400, src, 0.0, mics))
        t0 += 2400 / 48000
    audio = np.vstack(blocks)
    for k, reading in enumerate(heard):
        end = 2400 + 2560 + 2400 * k
        end -= end % 256  # the estimator reads whole 256-sample frames
        assert reading == pytest.approx(frame_energies(audio[end - 2560 : end]), rel=1e-12)
    assert len({h for h in heard}) == 4  # a new window every step


def test_snr_at_the_desired_pose_is_the_one_asked_for():
    """The fixed noise floor, measured on rendered audio at the desired pose."""
    sc = load_scenario("paper-positioning").with_overrides(**{"acoustics.snr_db": 10.0})
    source = build_source(sc)
    quiet = sc.with_overrides(**{"acoustics.snr_db": math.inf})
    mics, src, facing = _teach_geometry(sc, source)
    energies = []
    for scenario in (sc, quiet):
        listener = build_listener(scenario, build_source(scenario), duration=6.0)
        listener.reset(np.random.default_rng(3))
        energies.append(np.mean([listener.hear(0.0, mics, src, facing) for _ in range(100)]))
    noisy, clean = energies
    snr = 10 * np.log10(clean / (noisy - clean))
    assert snr == pytest.approx(10.0, abs=0.7)
    assert noise_powers(quiet, source) == [0.0]
