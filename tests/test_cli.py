"""The auralservo command line."""

import csv
import json

import pytest

from auralservo.cli import DEFAULT_SCENARIO, main
from auralservo.simulation.results import CSV_COLUMNS, csv_columns


def test_simulate_writes_the_three_outputs_and_prints_a_summary(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["simulate", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "converged" in printed and "final distance" in printed
    summary = json.loads((out / "summary.json").read_text())
    for key in ("final_distance_m", "final_bearing_deg", "converged", "steps"):
        assert key in summary
    assert summary["converged"] is True
    with (out / "trajectory.csv").open() as fh:
        rows = list(csv.reader(fh))
    assert tuple(rows[0]) == csv_columns(("rho", "energy"))
    assert tuple(rows[0][: len(CSV_COLUMNS)]) == CSV_COLUMNS
    assert len(rows) - 1 == summary["steps"]
    assert (out / "trajectory.png").stat().st_size > 10_000
    assert (out / "features.png").stat().st_size > 10_000
    assert (out / "diagnostics.png").stat().st_size > 10_000
    assert "seed" in (out / "scenario.toml").read_text()


def test_simulate_overrides_and_reports_non_convergence(tmp_path, capsys):
    out = tmp_path / "short"
    args = ["simulate", DEFAULT_SCENARIO, "--out", str(out), "--duration", "1",
            "--start", "6,1,0", "--no-plot"]  # fmt: skip
    assert main(args) == 0
    assert "did NOT converge" in capsys.readouterr().out
    summary = json.loads((out / "summary.json").read_text())
    assert summary["steps"] == 20 and summary["converged"] is False
    assert not (out / "trajectory.png").exists()


def test_bad_scenario_key_exits_2_naming_the_key(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('[servo]\ntask = "ild+energy"\ngian = 3\n')
    assert main(["simulate", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "servo.gian: unknown key" in capsys.readouterr().err


def test_scenarios_lists_the_builtins(capsys):
    assert main(["scenarios"]) == 0
    assert f"{DEFAULT_SCENARIO} (default)" in capsys.readouterr().out


def test_bad_start_pose_is_an_argparse_error(tmp_path):
    with pytest.raises(SystemExit):
        main(["simulate", "--start", "1,2", "--out", str(tmp_path)])


def test_docs_scenarios_md_is_the_generated_schema(capsys):
    from pathlib import Path

    assert main(["scenarios", "--schema"]) == 0
    generated = capsys.readouterr().out
    docs = Path(__file__).resolve().parents[1] / "docs" / "scenarios.md"
    assert docs.read_text() == generated, "regenerate: auralservo scenarios --schema"


def test_start_pose_in_a_wall_is_a_clear_error(tmp_path, capsys):
    args = ["simulate", "--out", str(tmp_path / "o"), "--start", "4,0,0", "--no-plot"]
    assert main(args) == 2
    assert "robot.start" in capsys.readouterr().err


def test_a_run_is_reproduced_from_its_resolved_scenario(tmp_path):
    first, second = tmp_path / "first", tmp_path / "second"
    args = ["--duration", "2", "--no-plot"]
    assert main(["simulate", "--out", str(first), *args]) == 0
    assert main(["simulate", str(first / "scenario.toml"), "--out", str(second), "--no-plot"]) == 0
    assert (first / "trajectory.csv").read_bytes() == (second / "trajectory.csv").read_bytes()


def test_scenario_with_a_wav_file_next_to_it(tmp_path):
    import numpy as np
    import soundfile

    rng = np.random.default_rng(0)
    soundfile.write(tmp_path / "source.wav", 0.1 * rng.standard_normal(16000), 16000)
    (tmp_path / "wav.toml").write_text(
        'engine = "signal"\nduration = 2.0\n[[environment.zones]]\nsize = [6.0, 5.0, 3.0]\n'
        "rt60 = 0.4\n[source]\n"
        'signal = { kind = "wav", path = "source.wav", power = 1.0 }\n'
        'trajectory = { kind = "static", position = [1.5, 2.5] }\n'
        "[robot]\nstart = [4.0, 2.0, 3.0]\n"
    )
    out = tmp_path / "out"
    assert main(["simulate", str(tmp_path / "wav.toml"), "--out", str(out), "--no-plot"]) == 0
    resolved = (out / "scenario.toml").read_text()
    assert str(tmp_path / "source.wav") in resolved
    again = tmp_path / "again"
    assert main(["simulate", str(out / "scenario.toml"), "--out", str(again), "--no-plot"]) == 0
    assert (again / "trajectory.csv").read_bytes() == (out / "trajectory.csv").read_bytes()
    # a recording is not stationary: the energy engine refuses it, naming the key
    args = ["simulate", str(out / "scenario.toml"), "--engine", "energy", "--out", str(again)]
    assert main(args) == 2
