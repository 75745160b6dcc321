"""Any generated scenario table either runs or gives one clear error line with exit 2; none
gives a traceback (the whole command-line path, in process)."""

import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from auralservo.cli import main

junk = st.one_of(
    st.booleans(),
    st.integers(min_value=-(2**63), max_value=2**63 - 1),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=5),
    st.lists(st.floats(-10, 10), max_size=4),
)
small = st.floats(min_value=-3.0, max_value=12.0)


def maybe(good):
    """Mostly plausible values, sometimes junk (so that one bad key rarely hides the rest)."""
    return st.one_of(*[good] * 12, junk)


kind_table = st.fixed_dictionaries(
    {},
    optional={
        "power": maybe(st.floats(0.0, 4.0)),
        "value": maybe(st.floats(0.0, 2.0)),
        "depth": maybe(st.floats(0.0, 3.0)),
        "position": maybe(st.lists(small, min_size=2, max_size=2)),
        "max_fraction": maybe(st.floats(0.0, 1.0)),
        "p": maybe(st.floats(0.0, 1.0)),
    },
)


def kind(names):
    return st.builds(lambda k, params: {"kind": k, **params}, st.sampled_from(names), kind_table)


zone = st.fixed_dictionaries(
    {"size": maybe(st.lists(st.floats(1.0, 12.0), min_size=3, max_size=3))},
    optional={"rt60": maybe(st.floats(0.0, 1.2)), "origin": maybe(st.lists(small, min_size=2,
              max_size=2)), "materials": maybe(st.sampled_from([0.3, 1.0, "brick_wall"]))},
)  # fmt: skip

scenario = st.fixed_dictionaries(
    {"duration": st.floats(0.05, 0.3)},  # short runs; bad durations are tested elsewhere
    optional={
        "seed": maybe(st.integers(0, 10)),
        "dt": maybe(st.floats(0.005, 0.1)),
        "engine": st.sampled_from(["freefield", "energy", "signal", "signal", "warp"]),
        "environment": st.fixed_dictionaries(
            {}, optional={"zones": st.lists(zone, max_size=2), "workspace": maybe(small)}
        ),
        "source": st.fixed_dictionaries({}, optional={
            "signal": kind(["white", "pink", "intermittent", "brown"]),
            "directivity": kind(["omni", "cardioid", "loudspeaker"]),
            "trajectory": kind(["static", "circle", "wobble"]),
            "height": maybe(st.floats(0.0, 3.0)),
        }),
        "robot": st.fixed_dictionaries({}, optional={
            "start": maybe(st.lists(small, min_size=3, max_size=3)),
            "mics": st.fixed_dictionaries({}, optional={"spacing": maybe(st.floats(0.0, 1.0)),
                                                        "left_channel": maybe(st.integers(0, 1))}),
        }),
        "servo": st.fixed_dictionaries({}, optional={
            "task": st.sampled_from(["ild", "energy", "ild+energy", "dance"]),
            "gain": kind(["adaptive", "constant"]),
            "estimate": kind(["fixed", "circle"]),
        }),
        "teach": st.fixed_dictionaries({}, optional={"distance": maybe(st.floats(0.0, 3.0)),
                                                     "rho": maybe(st.floats(0.0, 3.0)),
                                                     "windows": maybe(st.integers(0, 20))}),
        "acoustics": st.fixed_dictionaries({}, optional={
            "max_order": maybe(st.integers(0, 4)),
            "snr_db": maybe(st.floats(-100.0, 300.0)),
            "gain_mismatch_db": maybe(st.floats(-50.0, 50.0)),
        }),
    },
)  # fmt: skip


@settings(
    max_examples=35,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(table=scenario)
def test_any_table_runs_or_gives_one_clear_line(tmp_path, capsys, table):
    path = tmp_path / "generated.toml"
    path.write_text(tomli_w.dumps(table))
    capsys.readouterr()
    code = main(["simulate", str(path), "--out", str(tmp_path / "out"), "--no-plot"])
    err = capsys.readouterr().err
    assert "Traceback" not in err
    if code == 0:
        return
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("auralservo: error: "), err
