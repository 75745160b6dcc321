"""The batched law's staged form (a vectorized pass, the exponentials, the saturation) gives
law_one's commands bit for bit, robots the pass leaves to law_one included."""

from __future__ import annotations

import numpy as np
import pytest

from auralservo.batched import BatchedServo
from auralservo.batched import _law_kernel as lk
from auralservo.core.geometry import MicPair
from auralservo.core.servo import Servo


def _inputs(n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    e = np.exp(rng.normal(0.0, 2.0, size=(n, 2)))
    e[::17] = e[::17, ::-1] * 1e-8  # huge ILDs: saturated commands, tiny gains
    e[1::23, 1] = e[1::23, 0]  # rho = 1 exactly
    e[2::29] = 0.0  # silence
    e[3::31, 0] = np.nan  # a wall hit
    e[4::37, 1] = np.inf
    e_star = np.exp(rng.normal(0.0, 1.0, size=n))
    rho_star = np.exp(rng.normal(0.0, 0.3, size=n))
    return e, rho_star, e_star


@pytest.mark.parametrize(("task", "ild"), [("ild+energy", "ratio"), ("ild+energy", "log"),
                                           ("ild", "ratio")])  # fmt: skip
@pytest.mark.parametrize("limits", [(0.5, 1.0), (1e-3, 1e-3)])
def test_the_staged_law_is_law_one_bit_for_bit(task, ild, limits):
    servo = Servo(MicPair(), task=task, ild=ild)
    law = BatchedServo(servo).params.copy()
    law[lk.L_LIN], law[lk.L_ANG] = limits  # tight limits: most commands saturate
    n = 3 * lk.LAW_CHUNK + 37  # whole chunks and a partial one
    e, rho_star, e_star = _inputs(n, 4)
    want = np.array([lk.law_one(e[i, 0], e[i, 1], rho_star[i], e_star[i], law)
                     for i in range(n)])  # fmt: skip
    for f in (lk.law_serial, lk.law_batch):
        got = np.full((n, 2), -1.0)
        f(e, rho_star, e_star, law, got)
        np.testing.assert_array_equal(got, want)
    assert np.isfinite(want).all() and np.count_nonzero(want[:, 1]) > n // 2  # not all stops


def test_the_staged_law_takes_the_damped_solve_where_law_one_does():
    """With the estimate's depth at zero, the ILD row is (0, -offset r0) and the energy
    row (0, dd): the system is singular for every robot off the bisector, so the pass
    must leave them all to law_one, which damps (the undamped solve would divide by a
    zero determinant, and the robot would get a zero command instead)."""
    servo = Servo(MicPair(), task="ild+energy", ild="ratio")
    law = BatchedServo(servo).params.copy()
    assert law[lk.L_OFFSET] != 0.0
    law[lk.L_DEPTH] = 0.0
    e, rho_star, e_star = _inputs(lk.LAW_CHUNK, 5)
    want = np.array([lk.law_one(e[i, 0], e[i, 1], rho_star[i], e_star[i], law)
                     for i in range(e.shape[0])])  # fmt: skip
    got = np.zeros_like(want)
    lk.law_serial(e, rho_star, e_star, law, got)
    np.testing.assert_array_equal(got, want)
    assert np.isfinite(got).all() and np.count_nonzero(got[:, 1]) > e.shape[0] // 2


def test_commands_take_scalar_or_per_robot_targets_and_refuse_bad_ones():
    servo = BatchedServo(Servo(MicPair(), task="ild+energy", ild="ratio"))
    n = 50
    e, rho_star, e_star = _inputs(n, 6)
    got = servo.commands(e, e_star, rho_star)
    want = np.zeros((n, 2))
    lk.law_serial(e, rho_star, e_star, servo.params, want)
    np.testing.assert_array_equal(got, want)
    # a scalar, a 0-d and a length-1 array are every robot's
    for e1 in (2.5, np.float64(2.5), np.array(2.5), np.array([2.5])):
        np.testing.assert_array_equal(servo.commands(e, e1),
                                      servo.commands(e, np.full(n, 2.5), np.ones(n)))
    for bad in (0.0, -1.0, np.nan, np.inf):
        target = e_star.copy()
        target[n // 2] = bad
        with pytest.raises(ValueError, match="desired_energy"):
            servo.commands(e, target)
        with pytest.raises(ValueError, match="desired_rho"):
            servo.commands(e, e_star, np.where(np.arange(n) == 7, bad, 1.0))
    with pytest.raises(ValueError):
        servo.commands(e, e_star[:-1])  # one target short
