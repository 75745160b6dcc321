"""Nothing in a scenario makes the process use more than a few GiB; rooms have a maximum size.

The runs here happen in a subprocess under an address-space cap, so that a regression fails
the test instead of taking the machine down.
"""

import subprocess
import sys
import textwrap

import pytest

from auralservo.acoustics.rooms import MAX_ANECHOIC_SIZE, MAX_ROOM_SIZE, MAX_RT60, ShoeboxRoom

CAP_GIB = 2


def run_capped(tmp_path, toml: str) -> subprocess.CompletedProcess:
    scenario = tmp_path / "s.toml"
    scenario.write_text(toml)
    code = textwrap.dedent(
        f"""
        import resource, sys
        resource.setrlimit(resource.RLIMIT_AS, ({CAP_GIB} << 30, {CAP_GIB} << 30))
        from auralservo.cli import main
        sys.exit(main(["simulate", {str(scenario)!r}, "--out", {str(tmp_path / "o")!r},
                       "--no-plot"]))
        """
    )
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=300
    )


def room(size: float, engine: str, rt60: float = 0.5, max_order: int = 3) -> str:
    return (
        f'engine = "{engine}"\nduration = 0.1\n[[environment.zones]]\n'
        f"size = [{size}, {size}, {min(size, MAX_ROOM_SIZE)}]\nrt60 = {rt60}\n"
        "[robot]\nstart = [4.0, 2.0, 3.0]\n"
        '[source]\ntrajectory = { kind = "static", position = [1.5, 2.5] }\n'
        f"[acoustics]\nmax_order = {max_order}\n"
    )


def test_a_room_beyond_the_maximum_size_is_a_clear_error_not_15_gib(tmp_path):
    done = run_capped(tmp_path, room(10000.0, "energy"))
    assert done.returncode == 2, done.stderr
    assert "environment.zones[0].size[0]: must lie in [0, 1000]" in done.stderr
    assert "Traceback" not in done.stderr
    assert not (tmp_path / "o").exists()


def test_the_largest_room_at_the_longest_rt60_and_highest_order_runs_under_the_cap(tmp_path):
    from auralservo.experiments.schema import MAX_ORDER

    # the signal engine builds the energy engine too (for the expected energies)
    toml = room(MAX_ROOM_SIZE, "signal", rt60=MAX_RT60, max_order=MAX_ORDER)
    done = run_capped(tmp_path, toml + "[teach]\nwindows = 1\n")
    assert done.returncode == 0, done.stderr


def test_a_reverberant_room_beyond_100_m_is_named_when_parsed():
    from auralservo.experiments.schema import ScenarioError, parse_scenario

    zone = {"size": [150.0, 6.0, 3.0], "rt60": 0.5}
    with pytest.raises(ScenarioError) as info:
        parse_scenario({"environment": {"zones": [zone]}, "robot": {"start": [4.0, 2.0, 0.0]}})
    assert str(info.value).startswith(
        "environment.zones[0]: size: each side of a reverberant zone must be at most 100 m"
    )


def test_a_large_anechoic_zone_runs_under_the_cap(tmp_path):
    toml = room(MAX_ANECHOIC_SIZE, "energy").replace("rt60 = 0.5", "materials = 1.0")
    done = run_capped(tmp_path, toml)
    assert done.returncode == 0, done.stderr


@pytest.mark.parametrize(
    ("kwargs", "fragment"),
    [
        ({"size": (100.5, 6.0, 3.0), "rt60": 0.5}, "size: each side of a reverberant zone"),
        ({"size": (1000.5, 6.0, 3.0), "materials": 1.0}, "size: each side must be at most 1000"),
        ({"size": (8.0, 6.0, 3.0), "rt60": 10.5}, "rt60 must lie in (0, 10] s"),
        ({"size": (8.0, 6.0, 3.0), "materials": 0.0}, "materials: these walls absorb too little"),
        ({"size": (8.0, 6.0, 3.0), "materials": 0.001}, "Sabine reverberation time is 129 s"),
    ],
)
def test_rooms_beyond_the_bounds_are_refused_naming_the_parameter(kwargs, fragment):
    with pytest.raises(ValueError) as info:
        ShoeboxRoom(**kwargs)
    assert fragment in str(info.value)
