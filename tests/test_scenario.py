"""Scenario files: schema validation with clear errors, defaults, reproducibility."""

import re
import tomllib

import numpy as np
import pytest

from auralservo.experiments.build import build_servo, run_scenario
from auralservo.experiments.schema import (
    SCHEMA,
    ScenarioError,
    builtin_scenarios,
    dump_scenario,
    load_scenario,
    parse_scenario,
)


def test_defaults_fill_every_schema_key():
    sc = parse_scenario({})

    def walk(schema, data):
        for key, spec in schema.items():
            assert key in data
            if isinstance(spec, dict):
                walk(spec, data[key])

    walk(SCHEMA, sc.data)
    assert sc["servo"]["task"] == "ild+energy"
    assert sc["teach"]["distance"] == 0.8


@pytest.mark.parametrize(
    ("table", "fragment"),
    [
        ({"servo": {"gian": 1}}, "servo.gian: unknown key"),
        ({"durration": 3}, "durration: unknown key"),
        ({"duration": -1.0}, "duration: must be > 0"),
        ({"duration": "long"}, "duration: expected a finite number"),
        ({"seed": 1.5}, "seed: expected an integer"),
        ({"servo": {"task": "dance"}}, "servo.task: 'dance' is not one of"),
        ({"robot": {"start": [1, 2]}}, "robot.start: expected a list of 3 numbers"),
        ({"robot": {"mics": {"spacing": 0}}}, "robot.mics.spacing: must be > 0"),
        ({"robot": {"mics": {"left_channel": 2}}}, "robot.mics.left_channel"),
        ({"environment": {"zones": [{"rt60": 0.5}]}}, "environment.zones[0].size: required"),
        (
            {"environment": {"zones": [{"size": [4, 4, 3], "rt60": 0.5, "materials": 0.3}]}},
            "give rt60 or materials",
        ),  # fmt: skip
        ({"engine": "signal"}, "needs [[environment.zones]]"),
        ({"source": {"signal": {"power": 1}}}, "source.signal: expected a table with a 'kind'"),
        ({"teach": {"windows": 0}}, "teach.windows"),
    ],
)
def test_bad_keys_are_named_with_the_reason(table, fragment):
    with pytest.raises(ScenarioError) as info:
        parse_scenario(table)
    assert fragment in str(info.value)


def test_bad_factory_parameters_name_the_table():
    sc = parse_scenario({"servo": {"gain": {"kind": "constant", "valeu": 1.0}}})
    with pytest.raises(ScenarioError, match="servo.gain"):
        build_servo(sc)
    sc = parse_scenario({"source": {"signal": {"kind": "brown"}}})
    with pytest.raises(ScenarioError, match="source.signal: unknown signal kind 'brown'"):
        run_scenario(sc)


def test_bad_toml_and_missing_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("duration = = 3\n")
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_scenario(bad)
    with pytest.raises(ScenarioError, match="not found"):
        load_scenario(tmp_path / "missing.toml")
    with pytest.raises(ScenarioError, match="built-ins"):
        load_scenario("no-such-builtin")


def test_every_builtin_scenario_parses():
    names = builtin_scenarios()
    assert "freefield" in names
    for name in names:
        sc = load_scenario(name)
        assert sc.name == name
        assert names[name]  # each has a description


def test_resolved_scenario_round_trips_and_reproduces_the_run(tmp_path):
    sc = load_scenario("freefield").with_overrides(
        duration=6.0, **{"acoustics.fluctuation_dof": 200.0}
    )
    path = dump_scenario(sc, tmp_path / "scenario.toml")
    again = parse_scenario(tomllib.loads(path.read_text()))
    assert again.data == sc.data
    a, b = run_scenario(sc), run_scenario(again)
    assert np.array_equal(a.pose, b.pose) and np.array_equal(a.e_left, b.e_left)
    c = run_scenario(sc.with_overrides(seed=sc["seed"] + 1))
    assert not np.array_equal(a.e_left, c.e_left)


def test_snr_sets_a_fixed_noise_floor_from_the_desired_pose():
    sc = load_scenario("freefield").with_overrides(duration=2.0, **{"acoustics.snr_db": 20.0})
    result = run_scenario(sc)
    noise = result.metadata["noise_power"]
    e_star = result.desired["energy"]
    # E* includes the noise: E* = S + N with N = S / 100.
    assert noise == pytest.approx(e_star / 101.0, rel=1e-9)


@pytest.mark.parametrize("name", sorted(builtin_scenarios()))
def test_every_builtin_scenario_runs(name):
    sc = load_scenario(name).with_overrides(duration=1.0)
    result = run_scenario(sc)
    assert len(result) == 20
    assert np.all(np.isfinite(result.e_left)) and np.all(result.e_left > 0)
    assert np.all(np.isfinite(result.u)) and np.all(np.isfinite(result.omega))


def test_workspace_connects_touching_zones_and_stops_at_walls():
    from auralservo.experiments.build import workspace

    inside = workspace(load_scenario("paper-navigation"))
    assert inside(np.array([4.0, 3.0, 0.0]))  # in the lab room
    assert inside(np.array([7.95, 3.3, 0.0]))  # through the door into the hall
    assert inside(np.array([14.0, 3.3, 0.0]))  # hall to corridor
    assert not inside(np.array([4.0, 0.05, 0.0]))  # against the room's wall
    assert not inside(np.array([7.9, 0.5, 0.0]))  # mics in the wall beside the door
    assert workspace(load_scenario("freefield")) is None


@pytest.mark.parametrize(
    "materials",
    [0.3, "brickwork", {"west": 0.2, "east": 0.2, "south": "glass_window", "north": 0.3,
                        "floor": "carpet_cotton", "ceiling": 0.4}],
)  # fmt: skip
def test_zones_by_materials_run_and_keep_their_absorption(materials):
    from auralservo.experiments.build import build_environment

    sc = parse_scenario({"engine": "energy", "duration": 1.0,
                         "environment": {"zones": [{"size": [6.0, 5.0, 3.0],
                                                    "materials": materials}]},
                         "source": {"trajectory": {"kind": "static", "position": [1.5, 2.5]}},
                         "robot": {"start": [4.0, 2.0, 3.0]}})  # fmt: skip
    room = build_environment(sc).zones[0]
    assert all(0.0 < a < 1.0 for a in room.wall_absorption)
    assert 0.05 < room.sabine_rt60 < 10.0
    assert len(run_scenario(sc)) == 20


@pytest.mark.parametrize(
    ("materials", "fragment"),
    [(1.5, "must lie in [0, 1]"), ("unobtainium", "environment.zones[0]"), (True, "expected")],
)
def test_bad_materials_are_named(materials, fragment):
    table = {"engine": "energy", "environment": {"zones": [{"size": [6, 5, 3],
                                                            "materials": materials}]}}  # fmt: skip
    with pytest.raises(ScenarioError, match=re.escape(fragment)):
        run_scenario(parse_scenario(table))


def test_teaching_pose_outside_the_room_is_a_clear_error():
    sc = load_scenario("paper-positioning").with_overrides(
        **{"source.trajectory": {"kind": "static", "position": [0.5, 3.0], "heading": 3.1416}}
    )
    with pytest.raises(ScenarioError, match="teach.distance"):
        run_scenario(sc)


ROOM = {"zones": [{"size": [8.0, 6.0, 3.0], "rt60": 0.5}]}
IN_ROOM = {"environment": ROOM, "source": {"trajectory": {"kind": "static",
                                                          "position": [1.5, 3.0]}},
           "robot": {"start": [5.0, 3.0, 3.1]}}  # fmt: skip


def _with(table, **changes):
    import copy

    out = copy.deepcopy(table)
    for dotted, value in changes.items():
        node = out
        *parents, last = dotted.split(".")
        for part in parents:
            node = node.setdefault(part, {})
        node[last] = value
    return out


@pytest.mark.parametrize(
    ("changes", "fragment"),
    [
        ({"environment.crossfade": -1.0}, "environment.crossfade"),
        ({"environment.blend": -1.0}, "environment.blend"),
        ({"environment.blend": 2.0}, "environment.blend"),
        ({"duration": 0.01}, "duration"),
        ({"dt": 1e-5}, "dt"),
        ({"duration": 1e9}, "duration"),
        ({"seed": -1}, "seed"),
        ({"source.height": 5.0}, "source.height"),
        ({"robot.mics.height": 4.0}, "robot.mics.height"),
        ({"robot.mics.height": -1.0}, "robot.mics.height"),
        ({"acoustics.fluctuation_dof": -1.0}, "acoustics.fluctuation_dof"),
        ({"engine": "energy", "source.signal": {"kind": "intermittent"}}, "engine"),
    ],
)
def test_bad_values_are_rejected_when_parsed_naming_the_key(changes, fragment):
    with pytest.raises(ScenarioError) as info:
        parse_scenario(_with(IN_ROOM, **changes))
    assert str(info.value).startswith(fragment)


@pytest.mark.parametrize(
    ("changes", "fragment"),
    [
        ({"source.trajectory": {"kind": "static", "position": [-0.5, 3.0]}},
         "source.trajectory"),
        ({"source.trajectory": {"kind": "line", "start": [1.5, 3.0], "end": [12.0, 3.0],
                                "speed": 1.0}}, "source.trajectory: the source is outside"),
        ({"source.trajectory": {"kind": "waypoints", "points": [[1, 1], [2, 2]], "speed": 0.2,
                                "loop": "false"}}, "loop must be true or false"),
        ({"source.signal": {"kind": "wav", "path": "/no/such/file.wav"}}, "source.signal"),
    ],
)  # fmt: skip
def test_bad_sources_are_rejected_before_the_run_naming_the_key(changes, fragment):
    with pytest.raises(ScenarioError, match=re.escape(fragment)):  # when parsed, or built
        run_scenario(parse_scenario(_with(IN_ROOM, **changes)))


def test_negative_rt60_is_an_error_not_an_anechoic_room():
    with pytest.raises(ScenarioError, match=re.escape("environment.zones[0].rt60")):
        parse_scenario(_with(IN_ROOM, **{"environment.zones": [{"size": [8, 6, 3], "rt60": -0.5}]}))


def test_a_wobbling_source_is_reproducible_from_the_resolved_scenario(tmp_path):
    table = _with(IN_ROOM, duration=1.0, **{"source.trajectory": {
        "kind": "wobble", "base": {"kind": "static", "position": [1.5, 3.0]},
        "amplitude": 0.3, "jitter": 0.05}})  # fmt: skip
    sc = parse_scenario(table)
    assert isinstance(sc["source"]["trajectory"]["seed"], int)  # pinned from the seed
    again = parse_scenario(tomllib.loads((dump_scenario(sc, tmp_path / "s.toml")).read_text()))
    a, b = run_scenario(sc), run_scenario(again)
    assert np.array_equal(a.source, b.source) and np.array_equal(a.pose, b.pose)
    other = parse_scenario(_with(table, seed=5))
    assert other["source"]["trajectory"]["seed"] != sc["source"]["trajectory"]["seed"]


def test_tail_flag_reaches_the_energy_engine_and_the_snr_reference():
    from auralservo.experiments.build import build_listener, build_source, reference_power

    on = parse_scenario(_with(IN_ROOM, engine="energy"))
    off = parse_scenario(_with(IN_ROOM, engine="energy", **{"acoustics.tail": False}))
    mics = np.array([[5.0, 3.15, 0.4], [5.0, 2.85, 0.4]])
    heard = []
    for sc in (on, off):
        listener = build_listener(sc, build_source(sc))
        heard.append(listener.expected(mics, np.array([1.5, 3.0, 0.4]), 0.0).mean())
    assert heard[1] < 0.8 * heard[0]  # the tail carries much of the energy at 3.5 m
    assert reference_power(off, build_source(off)) < reference_power(on, build_source(on))


def test_freefield_engine_ignores_the_zones_for_its_snr_reference():
    from auralservo.experiments.build import build_source, reference_power

    sc = parse_scenario(_with(IN_ROOM, engine="freefield"))
    source = build_source(sc)
    free = parse_scenario(_with(IN_ROOM, engine="freefield", environment={"zones": []}))
    assert reference_power(sc, source) == reference_power(free, build_source(free))


def test_wav_without_power_sets_the_snr_from_its_own_level(tmp_path):
    import soundfile

    from auralservo.experiments.build import _signal_power, build_source, reference_power

    rng = np.random.default_rng(0)
    soundfile.write(tmp_path / "quiet.wav", 0.1 * rng.standard_normal(48000), 48000)
    wav = {"kind": "wav", "path": str(tmp_path / "quiet.wav")}
    table = _with(IN_ROOM, engine="signal", **{"source.signal": wav})
    sc = parse_scenario(table)
    source = build_source(sc)
    assert _signal_power(source.signal) == pytest.approx(0.01, rel=0.05)
    loud = parse_scenario(_with(table, **{"source.signal": {
        "kind": "wav", "path": str(tmp_path / "quiet.wav"), "power": 1.0}}))  # fmt: skip
    ratio = reference_power(loud, build_source(loud)) / reference_power(sc, source)
    assert ratio == pytest.approx(100.0, rel=0.05)
