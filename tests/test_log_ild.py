"""The paper's ILD feature gives the two sides different commands; the log-ILD, with its row
derived for ln rho itself, gives mirrored poses mirrored commands."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import auralservo as asv
from auralservo.core.estimates import FixedEstimate
from auralservo.core.interaction import (
    exact_ild_interaction,
    exact_log_ild_interaction,
    ild_from_geometry,
    ild_row,
    log_ild_row,
)
from auralservo.simulation.listeners import FreeFieldListener
from auralservo.simulation.robot import Unicycle

D = 0.31


def energies_for_db(db: float) -> tuple[float, float]:
    """(E_left, E_right) with E_M = 1 and 10 log10(E_right / E_left) = db."""
    r = 10 ** (db / 10)
    return 2.0 / (1.0 + r), 2.0 * r / (1.0 + r)


def servo(ild: str, task: str = "ild+energy", **kw) -> asv.Servo:
    s = asv.Servo(asv.MicPair(), task=task, ild=ild, **kw)
    s.set_desired(rho=1.0, energy=1.0)
    return s


def test_the_papers_feature_is_asymmetric_by_the_numbers():
    s = servo("ratio")
    right = s.step(*energies_for_db(+6.0))  # source on the right
    left = s.step(*energies_for_db(-6.0))
    assert right.command.omega == pytest.approx(-0.013, abs=5e-4)
    assert left.command.omega == pytest.approx(+0.507, abs=5e-3)
    far_right = s.step(*energies_for_db(+10.0))
    assert far_right.gain == pytest.approx(6e-7, rel=0.05)
    # ...and that stall is reported, not passed off as ok.
    assert far_right.status is asv.ServoStatus.GAIN_VANISHED
    assert s.step(*energies_for_db(-10.0)).status is asv.ServoStatus.OK


@pytest.mark.parametrize("db", [0.5, 3.0, 6.0, 10.0, 20.0])
@pytest.mark.parametrize("task", ["ild", "ild-pinv", "ild+energy"])
def test_the_log_ild_gives_mirrored_commands_for_mirrored_ilds(db, task):
    s = servo("log", task=task)
    right, left = s.step(*energies_for_db(+db)), s.step(*energies_for_db(-db))
    assert right.command.omega == pytest.approx(-left.command.omega, rel=1e-12, abs=1e-15)
    assert right.command.u == pytest.approx(left.command.u, rel=1e-12, abs=1e-15)
    assert right.gain == pytest.approx(left.gain, rel=1e-12)
    assert right.command.omega < 0 < left.command.omega


def _mirror(x: float, y: float, theta: float) -> tuple[float, float, float]:
    return x, -y, -theta


@settings(max_examples=60, deadline=None)
@given(
    x=st.floats(0.5, 3.0),
    y=st.floats(0.05, 2.0) | st.floats(-2.0, -0.05),  # off the axis: rho != 1 exactly
    theta=st.floats(-math.pi, math.pi),
    task=st.sampled_from(["ild", "ild-pinv", "ild+energy"]),
    estimate=st.sampled_from(["fixed", "circle"]),
)
def test_mirrored_poses_give_mirrored_commands_with_the_log_ild(x, y, theta, task, estimate):
    # A robot at (x, y, theta) and at its mirror image about the source's x axis, in free field.
    est = FixedEstimate() if estimate == "fixed" else asv.CircleEstimate()
    s = servo("log", task=task, estimate=est)
    mics = s.mics
    source = np.array([0.0, 0.0, mics.height])
    heard = []
    for pose in ((x, y, theta), _mirror(x, y, theta)):
        mics_xyz = Unicycle(mics).microphones_xyz(np.array(pose))
        heard.append(FreeFieldListener().expected(mics_xyz, source, 0.0))
    a = s.step(left=heard[0][0], right=heard[0][1])
    b = s.step(left=heard[1][0], right=heard[1][1])
    scale = max(abs(a.command.u), abs(a.command.omega), 1e-300)
    assert a.command.u == pytest.approx(b.command.u, abs=1e-9 * scale)
    assert a.command.omega == pytest.approx(-b.command.omega, abs=1e-9 * scale)


def test_the_papers_row_divided_by_rho_does_not_mirror():
    # At rho = 4 and its mirror 1/4, with the fixed estimate, L_rho-hat / rho differs by 2.9.
    est_r, est_l = FixedEstimate().estimate(4.0, D), FixedEstimate().estimate(0.25, D)
    right = np.array(ild_row(4.0, est_r.x, est_r.y, D)) / 4.0
    left = np.array(ild_row(0.25, est_l.x, est_l.y, D)) / 0.25
    assert left[2] / right[2] == pytest.approx(2.94, abs=0.01)
    # The log-ILD's rows are exact mirrors: v_x and omega entries equal, v_y opposite.
    lr, ll = log_ild_row(est_r.x, est_r.y, D), log_ild_row(est_l.x, est_l.y, D)
    assert lr[0] == pytest.approx(ll[0]) and lr[2] == pytest.approx(ll[2])
    assert lr[1] == pytest.approx(-ll[1])


@settings(max_examples=80, deadline=None)
@given(x=st.floats(-3, 3), y=st.floats(0.2, 3))
def test_the_log_row_is_the_exact_row_of_ln_rho(x, y):
    # At the true source, L_ln_rho = L_rho / rho (eq. 16), and it matches finite differences.
    rho = ild_from_geometry(x, y, D)
    np.testing.assert_allclose(
        exact_log_ild_interaction(x, y, D)[0], exact_ild_interaction(x, y, D)[0] / rho,
        rtol=1e-9, atol=1e-12,
    )  # fmt: skip
    h = 1e-6
    v = np.array([0.3, -0.2, 0.5])  # (v_x, v_y, omega) of the microphones in F_m

    def ln_rho(t: float) -> float:
        # X_s moves by -v - omega x X_s (eq. 14)
        xs = x + t * (-v[0] + v[2] * y)
        ys = y + t * (-v[1] - v[2] * x)
        return math.log(ild_from_geometry(xs, ys, D))

    fd = (ln_rho(h) - ln_rho(-h)) / (2 * h)
    assert fd == pytest.approx(float(np.dot(log_ild_row(x, y, D), v)), rel=1e-5, abs=1e-8)


def test_the_log_ild_is_taught_in_rho():
    s = asv.Servo(asv.MicPair(), ild="log")
    s.teach(left=1.0, right=2.0, rho=None)
    assert s.desired["rho"] == 2.0
    step = s.step(left=1.0, right=2.0)
    assert step.features[0] == pytest.approx(math.log(2.0)) and step.error[0] == 0.0
    assert step.names == ("log_rho", "energy")


def test_the_ild_option_is_checked():
    with pytest.raises(ValueError, match="ild must be one of ratio, log"):
        asv.Servo(asv.MicPair(), ild="logarithm")
