"""Run results as data, and the trajectory log flushed as a run goes."""

import csv
import math

import numpy as np

import auralservo as asv
from auralservo.simulation.driver import simulate, teach_servo
from auralservo.simulation.listeners import FreeFieldListener
from auralservo.simulation.results import CSV_COLUMNS
from auralservo.simulation.runlog import TrajectoryLog
from auralservo.simulation.trajectories import Static


def short_run(mics, on_step=None, duration=3.0):
    servo = asv.Servo(mics)
    teach_servo(servo, FreeFieldListener(), Static((0, 0)), 0.8)
    return simulate(servo, FreeFieldListener(), Static((0, 0)), (2.0, 1.0, math.pi),
                    duration=duration, desired_distance=0.8, on_step=on_step)  # fmt: skip


def test_result_columns_are_consistent(mics):
    r = short_run(mics)
    rows = r.rows()
    assert rows.shape == (len(r), len(CSV_COLUMNS))
    assert np.allclose(rows[:, CSV_COLUMNS.index("rho")], r.e_right / r.e_left)
    assert np.allclose(rows[:, CSV_COLUMNS.index("energy")], (r.e_left + r.e_right) / 2)
    assert np.allclose(np.diff(r.t), 0.05)
    assert r.summary()["steps"] == len(r)


def test_to_csv_matches_the_streamed_log(mics, tmp_path):
    log_path = tmp_path / "log.csv"
    with TrajectoryLog(log_path) as log:
        r = short_run(mics, on_step=log)
    r.to_csv(tmp_path / "after.csv")
    with log_path.open() as a, (tmp_path / "after.csv").open() as b:
        streamed, after = list(csv.reader(a)), list(csv.reader(b))
    assert streamed == after  # same header, same rows, every value written exactly
    assert len(after) == len(r) + 1
    assert streamed[0][-4:] == ["s_rho", "e_rho", "s_energy", "e_energy"]


def test_log_rows_are_on_disk_while_the_run_goes(mics, tmp_path):
    log_path = tmp_path / "log.csv"
    seen = []

    with TrajectoryLog(log_path) as log:

        def on_step(*args):
            log(*args)
            with log_path.open() as fh:
                seen.append(len(list(csv.reader(fh))) - 1)

        short_run(mics, on_step=on_step, duration=0.5)
    assert seen == list(range(1, 11))


def test_plots_return_axes_and_figures(mics):
    r = short_run(mics)
    ax = r.plot("trajectory", rooms=[(-1, -1, 4, 3)])
    assert ax.get_xlabel() == "x [m]"
    fig = r.plot("features")
    assert len(fig.axes) == 3


def test_the_success_metric_is_ten_percent_and_five_degrees_and_names_what_failed(mics):
    """One metric everywhere: within 10 % of the desired distance and 5 degrees of bearing,
    both configurable; the summary says which condition failed."""
    import dataclasses

    from auralservo.simulation.results import BEARING_TOL_DEG, DISTANCE_TOL

    assert (DISTANCE_TOL, BEARING_TOL_DEG) == (0.10, 5.0)
    r = short_run(mics, duration=40.0)
    assert r.converged() and r.summary()["failed"] == ""
    d0 = r.final_distance
    # Move the goal so that the final distance is 8 % off: inside 10 %, outside 5 %.
    off = dataclasses.replace(r, desired_distance=d0 / 1.08)
    assert off.converged() and not off.converged(distance_tol=0.05)
    assert off.failed_conditions(distance_tol=0.05) == ("distance",)
    assert off.judge(distance_tol=0.05).kind == "timeout"
    far = dataclasses.replace(r, desired_distance=d0 / 1.5)
    assert far.failed_conditions() == ("distance",) and far.summary()["failed"] == "distance"
    assert not far.converged() and far.outcome.kind == "timeout"
    # A bearing of b degrees fails at a tolerance below b only.
    b = abs(r.final_bearing_deg)
    assert r.failed_conditions(bearing_tol_deg=b / 2) == ("bearing",) or b == 0.0
