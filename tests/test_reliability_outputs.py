"""A failed run destroys nothing; each output file is complete or absent; --out is checked."""

import json

import pytest

from auralservo.cli import main

SHORT = ["--duration", "0.5"]


def snapshot(folder):
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def good_run(out, *extra):
    assert main(["simulate", "freefield", "--out", str(out), *SHORT, *extra]) == 0


@pytest.mark.parametrize(
    ("scenario", "fragment"),
    [
        ('[servo]\ngian = 3\n', "servo.gian: unknown key"),
        ('[source]\nsignal = { kind = "wav", path = "missing.wav" }\n', "source.signal"),
        ('[source]\nsignal = { kind = "brown" }\n', "source.signal"),
    ],
)
def test_a_rejected_run_leaves_the_previous_run_untouched(tmp_path, capsys, scenario, fragment):
    out = tmp_path / "out"
    good_run(out)
    before = snapshot(out)
    bad = tmp_path / "bad.toml"
    bad.write_text(scenario)
    assert main(["simulate", str(bad), "--out", str(out), "--no-plot"]) == 2
    assert fragment in capsys.readouterr().err
    assert snapshot(out) == before  # nothing removed, nothing added, nothing changed


def test_a_new_run_replaces_every_file_of_the_old_one(tmp_path):
    out = tmp_path / "out"
    good_run(out)  # with figures
    assert (out / "trajectory.png").exists()
    old = snapshot(out)
    assert main(["simulate", "freefield", "--out", str(out), "--duration", "0.3", "--seed", "5",
                 "--no-plot"]) == 0  # fmt: skip
    names = {p.name for p in out.iterdir()}
    assert names == {"scenario.toml", "trajectory.csv", "summary.json"}  # no stale figure
    assert "seed = 5" in (out / "scenario.toml").read_text()
    assert (out / "trajectory.csv").read_bytes() != old["trajectory.csv"]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is True and summary["steps"] == 6


def test_the_older_run_is_removed_only_once_the_new_one_starts(tmp_path, monkeypatch):
    import auralservo.experiments.build as build

    out = tmp_path / "out"
    good_run(out, "--no-plot")
    before = snapshot(out)
    seen = {}
    real = build.run_scenario

    def spy(scenario, on_step=None):
        seen["before_start"] = snapshot(out)  # built, not started: nothing changed yet
        return real(scenario, on_step=on_step)

    monkeypatch.setattr(build, "run_scenario", spy)
    assert main(["simulate", "freefield", "--out", str(out), "--duration", "0.3"]) == 0
    assert seen["before_start"] == before
    assert snapshot(out) != before


def test_a_scenario_file_with_a_byte_order_mark_is_read(tmp_path):
    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbf" + b'name = "bom"\nduration = 0.2\n')
    assert main(["simulate", str(path), "--out", str(tmp_path / "o"), "--no-plot"]) == 0
    assert 'name = "bom"' in (tmp_path / "o" / "scenario.toml").read_text()


def test_a_scenario_file_that_is_not_utf8_is_a_clear_error(tmp_path, capsys):
    path = tmp_path / "latin1.toml"
    path.write_bytes('name = "caf\xe9"\n'.encode("latin-1"))
    assert main(["simulate", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert f"{path}: a scenario file must be UTF-8 text; byte 11 is not" in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize(
    ("make", "fragment"),
    [
        (lambda tmp: "", "--out: empty path"),
        (lambda tmp: (tmp / "f").write_text("x") and str(tmp / "f"), "exists and is not a dir"),
        (lambda tmp: (tmp / "f").write_text("x") and str(tmp / "f" / "sub"), "which is a file"),
        (lambda tmp: "/proc/auralservo/out", "--out: cannot write in /proc"),
        (lambda tmp: "/sys/auralservo-out", "--out: cannot write in /sys"),
    ],
)
def test_an_unusable_out_is_a_clear_error_before_anything_runs(
    tmp_path, capsys, monkeypatch, make, fragment
):
    monkeypatch.chdir(tmp_path)
    out = make(tmp_path)
    assert main(["simulate", "freefield", "--out", out, "--no-plot"]) == 2
    err = capsys.readouterr().err
    assert fragment in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "trajectory.csv").exists()  # not the working directory
