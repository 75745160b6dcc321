"""Bad scenario values end in one clear line naming the key, exit status 2, no traceback."""

import json

import numpy as np
import pytest

from auralservo.acoustics.directivity import DIRECTIVITY_KINDS
from auralservo.acoustics.signals import SIGNAL_KINDS
from auralservo.cli import _parser, main
from auralservo.core.estimates import ESTIMATE_KINDS
from auralservo.core.gains import GAIN_KINDS
from auralservo.core.servo import TASKS
from auralservo.experiments.schema import (
    MAX_RUN_HOURS,
    SCHEMA,
    estimated_seconds,
    parse_scenario,
    schema_markdown,
)
from auralservo.simulation.trajectories import TRAJECTORY_KINDS

ROOM = (
    'engine = "signal"\nduration = 0.2\n[[environment.zones]]\nsize = [6.0, 5.0, 3.0]\n'
    "rt60 = 0.4\n[robot]\nstart = [4.0, 2.0, 3.0]\n"
    '[source]\ntrajectory = { kind = "static", position = [1.5, 2.5] }\n'
)
FREE = "duration = 0.2\n"


def run_cli(tmp_path, capsys, toml: str, *extra: str) -> tuple[int, str]:
    path = tmp_path / "s.toml"
    path.write_text(toml)
    code = main(["simulate", str(path), "--out", str(tmp_path / "o"), "--no-plot", *extra])
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return code, err


def one_error_line(err: str) -> str:
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("auralservo: error: ")
    return lines[0].removeprefix("auralservo: error: ")


@pytest.mark.parametrize(
    ("toml", "key"),
    [
        (FREE + '[source]\nsignal = { kind = "white", power = 0.0 }\n', "source.signal.power"),
        (FREE + "[acoustics]\nsnr_db = -4000\n", "acoustics.snr_db: must lie in [-60, 200]"),
        (FREE + "[acoustics]\nsnr_db = 4000\n", "acoustics.snr_db: must lie in [-60, 200]"),
        (ROOM + "[acoustics]\nself_noise_db = 4000\n", "acoustics.self_noise_db: must lie in"),
        (ROOM + "[acoustics]\ngain_mismatch_db = 1e6\n", "acoustics.gain_mismatch_db: must lie"),
        (ROOM.replace("rt60 = 0.4", "rt60 = 0.4\nsnr_db = -1e4"), "environment.zones[0].snr_db"),
        (FREE + "[teach]\nwindows = 1000000000\n", "teach.windows: must lie in [1, 1000]"),
        (ROOM + "[acoustics]\nmax_order = 200\n", "acoustics.max_order: must lie in [0, 30]"),
        (FREE + "[teach]\nrho = 1e300\n", "teach.rho: must lie in"),
        (FREE + "[teach]\nrho = 1e-9\n", "teach.rho: must be 0 (learn it)"),
        (FREE + "dt = 100.0\n", "dt: must lie in"),
        (FREE + "[robot]\nstart = [1e308, 0, 0]\n", "robot.start: (1e+308, 0) is outside the "
         "free-field workspace |x|, |y| <= 50 m (environment.workspace)"),
        (FREE + "[robot]\nstart = [1, 0, 1e308]\n", "robot.start: theta must lie in"),
        (ROOM.replace("start = [4.0, 2.0, 3.0]", "start = [40.0, 2.0, 3.0]"),
         "robot.start: (40, 2) is outside every zone"),
        (ROOM.replace("position = [1.5, 2.5]", "position = [-3.0, 2.5]"),
         "source.trajectory: the source is outside every zone at t = 0.00 s"),
        (FREE + '[source]\ntrajectory = { kind = "static", position = [70.0, 0.0] }\n',
         "source.trajectory: the source is outside the free-field workspace"),
        (FREE + "[environment]\nworkspace = 1.0\n", "robot.start: (2, 0) is outside the "
         "free-field workspace |x|, |y| <= 1 m"),
        (FREE + "[environment]\nworkspace = 2.5\n[robot]\nstart = [0.5, 0, 0]\n"
         '[source]\ntrajectory = { kind = "static", position = [2.0, 0.0] }\n',
         "teach.distance: the teaching pose (2.8, 0) is outside"),
        (FREE + "[servo]\nlinear_limit = 1e300\n", "servo.linear_limit: must lie in"),
        (FREE + "[robot.mics]\nspacing = 1e6\n", "robot.mics.spacing: must lie in"),
        (FREE + "seed = -3\n", "seed: must lie in"),
        # the gain, estimate and velocity constructors check their parameters (core)
        (FREE + '[servo]\ngain = { kind = "constant", value = true }\n', "servo.gain"),
        (FREE + '[servo]\nestimate = { kind = "circle", max_fraction = "0.5" }\n',
         "servo.estimate"),
    ],
)  # fmt: skip
def test_bad_values_give_one_line_naming_the_key_and_exit_2(tmp_path, capsys, toml, key):
    code, err = run_cli(tmp_path, capsys, toml)
    assert code == 2
    assert one_error_line(err).startswith(key), err
    assert not (tmp_path / "o").exists()  # nothing touched before the run starts


def test_a_run_that_would_take_hours_is_refused_up_front(tmp_path, capsys):
    toml = ROOM.replace("duration = 0.2", "duration = 20000.0") + "[acoustics]\nmax_order = 30\n"
    code, err = run_cli(tmp_path, capsys, toml)
    assert code == 2
    line = one_error_line(err)
    assert line.startswith("duration: this run would take about") and "acoustics.max_order" in line
    assert f"the limit is {MAX_RUN_HOURS:g} h" in line


def test_the_cost_estimate_grows_with_order_duration_and_engine():
    base = {"environment": {"zones": [{"size": [8.0, 6.0, 3.0], "rt60": 0.5}]},
            "robot": {"start": [4.0, 2.0, 0.0]},
            "source": {"trajectory": {"kind": "static", "position": [1.5, 3.0]}}}  # fmt: skip
    cost = {}
    for engine in ("energy", "signal"):
        for order in (3, 30):
            table = {**base, "engine": engine, "acoustics": {"max_order": order}}
            cost[engine, order] = estimated_seconds(parse_scenario(table).data)
    assert cost["signal", 30] > 10 * cost["signal", 3] > 10 * cost["energy", 3]
    assert cost["energy", 30] > cost["energy", 3]
    longer = estimated_seconds(parse_scenario({**base, "duration": 80.0}).data)
    assert longer == pytest.approx(2 * estimated_seconds(parse_scenario(base).data), rel=0.01)


def test_the_default_bounds_admit_every_builtin_scenario():
    from auralservo.experiments.schema import builtin_scenarios, load_scenario

    for name in builtin_scenarios():
        load_scenario(name)


@pytest.mark.parametrize(
    ("args", "different"), [(["--seed", "7"], ["--seed", "8"])]
)
def test_seed_flag_equals_seed_in_the_file_for_a_wobbling_source(tmp_path, args, different):
    wobble = (
        "duration = 2.0\n[source]\ntrajectory = { kind = \"wobble\", base = { kind = "
        '"static", position = [0.0, 0.0] }, amplitude = 0.3, jitter = 0.1 }\n'
    )
    paths = {}
    for label, toml, flags in (
        ("file7", "seed = 7\n" + wobble, []),
        ("flag7", wobble, args),
        ("flag8", wobble, different),
    ):
        (tmp_path / f"{label}.toml").write_text(toml)
        out = tmp_path / label
        assert main(["simulate", str(tmp_path / f"{label}.toml"), "--out", str(out),
                     "--no-plot", *flags]) == 0  # fmt: skip
        paths[label] = (out / "trajectory.csv").read_text()
        resolved = (out / "scenario.toml").read_text()
        assert "seed = " in resolved
    assert paths["flag7"] == paths["file7"]
    assert paths["flag8"] != paths["flag7"]
    # the source paths themselves differ, not only the robot's
    header = (tmp_path / "flag7" / "trajectory.csv").read_text().splitlines()[0].split(",")
    src = [header.index(c) for c in header if c.startswith("source")]
    cols = [np.loadtxt((tmp_path / k / "trajectory.csv"), delimiter=",", skiprows=1,
                       usecols=src) for k in ("flag7", "flag8")]  # fmt: skip
    assert not np.array_equal(cols[0], cols[1])


def test_schema_choices_and_kind_names_come_from_the_registries():
    assert SCHEMA["servo"]["task"].choices == tuple(TASKS)
    text = schema_markdown()
    for registry in (SIGNAL_KINDS, DIRECTIVITY_KINDS, TRAJECTORY_KINDS, GAIN_KINDS,
                     ESTIMATE_KINDS):  # fmt: skip
        for name in registry:
            assert f"`{name}`" in text
    engine = next(a for a in _parser()._subparsers._group_actions[0].choices["simulate"]._actions
                  if a.dest == "engine")  # fmt: skip
    assert tuple(engine.choices) == SCHEMA["engine"].choices


def test_bounds_are_documented_in_the_schema_reference():
    text = schema_markdown()
    for fragment in ("`snr_db` | number | `inf` |", "in [-60, 200] or inf", "in [0, 30]",
                     "in [1, 1000]", "`workspace` | number | `50.0`", "in [-40, 40]"):  # fmt: skip
        assert fragment in text


def test_summary_of_a_finished_run_says_complete(tmp_path, capsys):
    code, _ = run_cli(tmp_path, capsys, FREE)
    assert code == 0
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["complete"] is True


def _wavs(folder):
    import soundfile

    noise = 0.1 * np.random.default_rng(0).standard_normal(16000)
    soundfile.write(folder / "empty.wav", np.zeros(0), 16000)
    soundfile.write(folder / "silent.wav", np.zeros(16000), 16000)
    nan = noise.copy()
    nan[100] = np.nan
    soundfile.write(folder / "nan.wav", nan, 16000, subtype="FLOAT")
    (folder / "text.wav").write_text("not audio")
    soundfile.write(folder / "mono.wav", noise, 16000)


@pytest.mark.parametrize(
    ("signal", "fragment"),
    [
        ('path = "empty.wav"', "empty.wav' is empty"),
        ('path = "silent.wav"', "silent.wav' is silent"),
        ('path = "silent.wav", power = 1.0', "silent.wav' is silent"),
        ('path = "nan.wav"', "nan.wav' contains non-finite samples"),
        ('path = "text.wav"', "cannot read audio file"),
        ('path = "mono.wav", channel = 3', "channel 3 out of range"),
    ],
)
def test_bad_wav_sources_give_one_line_naming_the_key(tmp_path, capsys, signal, fragment):
    _wavs(tmp_path)
    toml = ROOM + f'signal = {{ kind = "wav", {signal} }}\n'
    code, err = run_cli(tmp_path, capsys, toml)
    assert code == 2
    line = one_error_line(err)
    assert line.startswith("source.signal: ") and fragment in line
