"""Sweeps: the same table for any number of workers, on a Dask cluster, and after a kill
and --resume; clear errors for bad input."""

from __future__ import annotations

import argparse
import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from auralservo.cli import main
from auralservo.experiments.cli import build_sweep, register
from auralservo.experiments.schema import load_scenario
from auralservo.experiments.sweep import (
    Axis,
    Sweep,
    SweepError,
    load_sweep,
    run_sweep,
    wilson_interval,
)

SRC = str(Path(__file__).resolve().parents[1] / "src")


def small_sweep(duration: float = 4.0, starts: int = 3) -> Sweep:
    sc = load_scenario("paper-orientation").with_overrides(engine="energy", duration=duration)
    axes = (Axis("environment.zones.0.rt60", (0.0, 0.6)), Axis("start.distance", (0.5, 2.0)))
    return Sweep(sc, axes, starts=starts, seed=11,
                 start={"distance": [1.0, 2.0], "bearing_deg": [-60.0, 60.0]})  # fmt: skip


def read(path: Path) -> list[list[str]]:
    with path.open() as fh:
        return list(csv.reader(fh))


def test_a_sweep_gives_the_same_table_at_one_and_two_workers(tmp_path):
    sweep = small_sweep()
    one = run_sweep(sweep, tmp_path / "one", workers=1, batch=1)
    two = run_sweep(sweep, tmp_path / "two", workers=2, batch=1)
    for name in ("episodes.csv", "summary.csv"):
        assert (tmp_path / "one" / name).read_bytes() == (tmp_path / "two" / name).read_bytes()
    rows = one.rows
    assert [int(r["index"]) for r in rows] == list(range(12)) and two.ran == 12
    assert len({r["seed"] for r in rows}) == 12  # every episode its own seed
    # start j is the same pose in every cell of the same start distance (common draws)
    same = [r for r in rows if r["start.distance"] == "2.0" and r["start"] == "1"]
    assert len(same) == 2 and same[0]["x0"] == same[1]["x0"]
    assert all(abs(float(r["start_distance_m"]) - float(r["start.distance"])) < 1e-9
               for r in rows)  # fmt: skip
    assert all(abs(float(r["start_bearing_deg"])) <= 60.0 + 1e-9 for r in rows)
    # the resolved sweep file reproduces the table
    run_sweep(load_sweep(tmp_path / "one/sweep.toml"), tmp_path / "again")
    assert read(tmp_path / "again/episodes.csv") == read(tmp_path / "one/episodes.csv")
    # the summary: one row per cell, the success rate inside its Wilson interval
    assert len(one.summary) == 4
    for cell in one.summary:
        assert cell["episodes"] == 3
        assert cell["success_lo95"] <= cell["success_rate"] <= cell["success_hi95"]
        assert cell["converged"] + cell["failed_bearing"] + cell["failed_distance"] + cell[
            "failed_both"] == 3  # fmt: skip


def test_a_sweep_on_a_dask_local_cluster_gives_the_same_table(tmp_path):
    from dask.distributed import Client, LocalCluster

    sweep = small_sweep(starts=2)
    local = run_sweep(sweep, tmp_path / "local")
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                      dashboard_address=None) as cluster, Client(cluster) as client:  # fmt: skip
        dask = run_sweep(sweep, tmp_path / "dask", scheduler=client, batch=2)
    assert dask.ran == len(sweep) == 8
    assert (tmp_path / "dask/episodes.csv").read_bytes() == (
        tmp_path / "local/episodes.csv").read_bytes()  # fmt: skip
    assert dask.summary == local.summary


def test_a_killed_sweep_resumes_without_redoing_any_episode(tmp_path):
    out = tmp_path / "sweep"
    cmd = [sys.executable, "-m", "auralservo.cli", "sweep", "paper-orientation",
           "--engine", "energy", "--vary", "environment.zones.0.rt60=0.0,0.3,0.6,0.9",
           "--vary", "duration=8", "--starts", "20", "--distance", "0.5,3",
           "--bearing=-60,60", "--seed", "5",
           "--out", str(out), "--no-plot"]  # fmt: skip
    env = {**os.environ, "PYTHONPATH": SRC}
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    episodes = out / "episodes.csv"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None:
        if episodes.is_file() and len(episodes.read_text().splitlines()) > 1 + 10:
            break
        time.sleep(0.01)
    assert proc.poll() is None, proc.communicate()
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    kept = read(episodes)[1:]
    assert 10 <= len(kept) < 80, "the sweep must be killed partway"
    with episodes.open("a") as fh:  # a row torn by the kill is dropped and redone
        fh.write("79,3,0.9,8.0,19,0,12")
    done = {int(r[0]) for r in kept}
    seen: list[int] = []
    parser = argparse.ArgumentParser()
    register(parser.add_subparsers(dest="command"))  # the command's own parser
    args = parser.parse_args(cmd[3:] + ["--resume"])
    result = run_sweep(build_sweep(args), out, resume=True,
                       on_row=lambda r: seen.append(r["index"]))  # fmt: skip
    assert not done & set(seen), "an episode was redone"
    assert sorted(done | set(seen)) == list(range(80)) and result.ran == 80 - len(done)
    fresh = run_sweep(build_sweep(parser.parse_args(cmd[3:-3] + ["--out", str(tmp_path / "b")])),
                      tmp_path / "b")  # fmt: skip
    assert read(episodes) == read(tmp_path / "b" / "episodes.csv")
    assert len(fresh.rows) == 80


@pytest.mark.parametrize("argv, needle", [
    (["--vary", "acoustics.snr_db"], "--vary: expected KEY=V1,V2"),
    (["--vary", "acoustics.snrdb=10,20"], "acoustics.snrdb: unknown key"),
    (["--vary", "environment.zones.3.rt60=0.2"], "environment.zones.3: no item 3"),
    (["--vary", "servo.task=ild,spin"], "servo.task: 'spin' is not one of"),
    (["--vary", "acoustics.max_order=-1"], "acoustics.max_order: must lie in [0, 30], got -1"),
    (["--vary", "start.heading=1"], "start.heading: unknown start key"),
    (["--starts", "-2"], "--starts: must be >= 0"),
    (["--starts", "2", "--distance", "3,1"], "start.distance: expected finite low <= high"),
])  # fmt: skip
def test_bad_sweep_input_is_one_line_naming_the_key(argv, needle, tmp_path, capsys):
    code = main(["sweep", "paper-orientation", "--engine", "energy", *argv,
                 "--out", str(tmp_path / "o"), "--no-plot"])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and needle in err and "Traceback" not in err, err
    assert len(err.strip().splitlines()) == 1


def test_resume_against_a_different_sweep_is_refused(tmp_path, capsys):
    base = ["sweep", "paper-orientation", "--engine", "energy", "--vary",
            "environment.zones.0.rt60=0,0.4", "--out", str(tmp_path / "o"),
            "--no-plot"]  # fmt: skip
    assert main([*base, "--seed", "1"]) == 0
    capsys.readouterr()
    assert main([*base, "--seed", "2", "--resume"]) == 2
    err = capsys.readouterr().err
    assert "--resume" in err and "sweep.seed" in err and len(err.strip().splitlines()) == 1
    assert main([*base, "--seed", "1"]) == 2  # nothing is overwritten without --resume
    assert "already holds a sweep" in capsys.readouterr().err
    assert main([*base, "--seed", "1", "--resume"]) == 0  # the same sweep: nothing to redo
    assert "(0 run now)" in capsys.readouterr().out


def test_wilson_interval():
    assert wilson_interval(0, 10) == pytest.approx((0.0, 0.2775), abs=1e-4)
    assert wilson_interval(5, 10) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    assert wilson_interval(10, 10)[1] == pytest.approx(1.0)


def test_a_sweep_names_a_value_the_schema_rejects_with_its_cell():
    sc = load_scenario("paper-orientation").with_overrides(engine="energy")
    pattern = r"zones\[0\]\.rt60: must lie in \[0, 10\].*environment\.zones\.0\.rt60=-1"
    with pytest.raises(SweepError, match=pattern):
        Sweep(sc, (Axis("environment.zones.0.rt60", (0.2, -1.0)),)).checked()


def test_the_sweep_command_writes_its_figures_for_any_kind_of_value(tmp_path, capsys):
    out = tmp_path / "o"
    code = main(["sweep", "paper-positioning", "--engine", "energy", "--vary", "duration=2",
                 "--vary", "robot.start=[5.0,1.8,2.5],[3.6,3.0,3.1]", "--out", str(out)])
    assert code == 0, capsys.readouterr().err
    assert {p.name for p in out.glob("*.png")} == {"success.png", "bearing.png"}
    assert load_sweep(out / "sweep.toml").axes[1].values == ([5.0, 1.8, 2.5], [3.6, 3.0, 3.1])
