"""SIGINT and SIGTERM end a real run with one line and status 130 / 143, outputs marked
incomplete; a killed run's partial files are replaced by the next run."""

import csv
import json
import signal
import subprocess
import sys
import time

import pytest

LONG = ["--duration", "20000", "--no-plot"]  # free field: runs for minutes unless stopped


def start_run(out):
    cmd = [sys.executable, "-m", "auralservo.cli", "simulate", "freefield", "--out", str(out)]
    proc = subprocess.Popen(cmd + LONG, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:  # until the run has started and logged some rows
        staged = list(out.glob(".run-*/trajectory.csv"))
        if staged and staged[0].stat().st_size > 5000:
            return proc
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.05)
    proc.kill()
    raise AssertionError("the run did not start")


def check_running_outputs(out):
    """While the run goes, every file in out is complete: the scenario, a summary saying so."""
    assert {p.name for p in out.iterdir() if not p.name.startswith(".")} == {
        "scenario.toml",
        "summary.json",
    }
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is False and summary["running"] is True
    assert "seed" in (out / "scenario.toml").read_text()


@pytest.mark.parametrize(("sig", "status"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_ends_the_run_with_one_line_and_marks_the_outputs_incomplete(
    tmp_path, sig, status
):
    out = tmp_path / "out"
    proc = start_run(out)
    check_running_outputs(out)
    proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == status, stderr
    assert "Traceback" not in stderr
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"auralservo: interrupted by {sig.name} at t =")
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is False and summary["stopped_by"] == sig.name
    with (out / "trajectory.csv").open() as fh:
        rows = list(csv.reader(fh))
    assert len(rows) - 1 == summary["steps"] > 10
    assert float(rows[-1][0]) == pytest.approx(summary["time_reached_s"])
    assert not list(out.glob(".run-*"))  # the staging folder is gone


def test_a_killed_run_is_marked_incomplete_and_replaced_by_the_next_run(tmp_path):
    from auralservo.cli import main

    out = tmp_path / "out"
    proc = start_run(out)
    proc.kill()
    proc.communicate(timeout=60)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is False  # what a kill leaves says so
    assert (out / summary["partial_trajectory"]).stat().st_size > 0  # and nothing is lost
    assert main(["simulate", "freefield", "--out", str(out), "--duration", "0.5", "--no-plot"]) == 0
    assert not list(out.glob(".run-*"))
    assert json.loads((out / "summary.json").read_text())["complete"] is True
