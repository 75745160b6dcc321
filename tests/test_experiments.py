"""The paper's experiments in their quick form (energy engine): each asserts the behaviour
the paper reports, or pins what this simulator shows where it disagrees."""

from __future__ import annotations

import pytest

from auralservo.cli import main
from auralservo.experiments.paper import run_experiment


def run(name, tmp_path):
    report = run_experiment(name, tmp_path / name, engine="energy", quick=True, workers=1)
    text = (tmp_path / name / "report.md").read_text()
    assert "the paper reports | this simulation shows" in text
    assert f"auralservo experiment {name} --engine energy --quick" in text
    assert list((tmp_path / name).glob("*.png")), "figures"
    return report


def test_fig3_orientation_error_grows_with_rt60_and_with_distance(tmp_path):
    f = run("fig3", tmp_path).figures
    by_rt, by_d = f["error_by_rt60"], f["error_by_distance"]
    rts, ds = sorted(by_rt), sorted(by_d)
    assert by_rt[rts[0]] < by_rt[rts[1]] < by_rt[rts[2]]
    assert by_d[ds[0]] < by_d[ds[1]] < by_d[ds[2]]
    assert by_rt[rts[-1]] > 3 * by_rt[rts[0]] and by_d[ds[-1]] > 10 * by_d[ds[0]]
    wall_csv = tmp_path / "fig3" / "fig3_error_by_wall_distance.csv"
    assert wall_csv.is_file()
    # the paper: the bias is worst near walls; here too, in the reverberant rooms. The
    # quick form has 2-3 episodes within 0.5 m of a wall per RT60, too few for that bin
    # alone (the full form: 24.8 deg within 0.5 m against 10.2 deg beyond 1 m), so the
    # quick form compares the episodes within 1 m of a wall with those beyond.
    import csv

    rows = [r for r in csv.DictReader(wall_csv.open()) if float(r["rt60_s"]) > 0]

    def mean_error(keep):
        sel = [r for r in rows if keep(float(r["wall_mid"]))]
        n = sum(int(r["episodes"]) for r in sel)
        return sum(float(r["mean_abs_error_deg"]) * int(r["episodes"]) for r in sel) / n

    assert mean_error(lambda w: w < 1.0) > 1.2 * mean_error(lambda w: w > 1.0)


def test_fig5_features_converge_from_every_start_but_the_pose_not_always(tmp_path):
    """The paper: the robot reaches a pose satisfying the desired features from every
    start. Here the features converge from every start; with the directional loudspeaker
    one start ends 12 degrees off facing it (the bearing condition fails), as the paper
    says the admissible poses are shaped by the loudspeaker."""
    f = run("fig5", tmp_path).figures
    assert f["features_converged"] == f["episodes"] == 3
    assert f["collisions"] == 0
    assert all(abs(d - 0.8) < 0.1 * 0.8 for d in f["final_distance_m"])
    assert f["converged"] == 2 and f["failed"]["bearing"] == 1


def test_fig7_follows_the_moving_source(tmp_path):
    f = run("fig7", tmp_path).figures
    assert not f["collision"] and f["max_distance_m"] < 1.5
    assert f["mean_distance_second_half_m"] < 1.1  # desired 0.8: it lags
    assert f["mean_abs_bearing_second_half_deg"] < 5.0


def test_fig8_never_loses_the_source(tmp_path):
    f = run("fig8", tmp_path).figures
    assert not f["lost"] and not f["collision"]
    assert f["max_distance_m"] < 4.0 and abs(f["final_distance_m"] - 0.8) < 0.08


def test_fig9_follows_the_quadrotor(tmp_path):
    f = run("fig9", tmp_path).figures
    assert not f["collision"] and f["max_distance_m"] < 2.0
    assert f["mean_abs_bearing_second_half_deg"] < 15.0


def test_frontback_sources_behind_detour_and_hit_walls_in_the_room(tmp_path):
    f = run("frontback", tmp_path).figures
    free, room = f["free field"], f["8 x 6 m room"]
    assert free["collision"] == 0  # no walls
    assert room["collision"] > 0.3  # the detour ends against a wall (DESIGN section 10)
    assert free["path_before_turn_median_m"] > 1.0  # it drives away before turning
    assert room["converged"] < 1.0


def test_the_kernels_contain_the_desired_pose(tmp_path):
    f = run("kernels", tmp_path).figures
    assert f["desired_in_set"]
    assert f["residual_ild"] < 1e-12 and f["residual_combined"] < 1e-12
    assert 0.75 < f["both_radius_min_m"] <= f["both_radius_max_m"] < 0.85
    assert f["both_facing_max_abs_deg"] < 5.0
    # rho and E alone cannot tell front from back: the set has a twin facing away
    assert f["both_behind_poses"] == f["both_ahead_poses"] > 0


def test_an_unknown_experiment_is_a_one_line_error(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["experiment", "fig42"])
    assert exc.value.code == 2 and "fig42" in capsys.readouterr().err
