"""Scenario files: schema validation with clear errors, defaults, reproducibility."""

import re
import tomllib

import numpy as np
import pytest

from auralservo.runner import build_servo, run_scenario
from auralservo.scenario import (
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
    from auralservo.runner import workspace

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
    from auralservo.runner import build_environment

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
