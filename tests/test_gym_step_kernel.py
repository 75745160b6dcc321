"""The vector environment's compiled step outputs against the NumPy forms they stand for
(``gym.spaces.observe``, ``gym.spaces.reward``, ``BatchedWorld.truth``), and a vector step
against those forms on the world it stepped."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest

import auralservo.gym as ag
from auralservo.batched.world import COLLISION, RUNNING, TIMEOUT
from auralservo.gym import _step_kernel as sk
from auralservo.gym import spaces as sp


def _energies(rng: np.random.Generator, n: int) -> np.ndarray:
    e = rng.lognormal(0.0, 3.0, size=(n, 2))
    e[0] = (np.nan, np.nan)  # a wall hit: nothing heard
    e[1] = (0.0, 2.0)  # ln rho = +inf, clipped
    e[2] = (0.0, 0.0)  # ln rho = NaN, kept
    e[3] = (1e40, 1e-40)  # raw energies beyond their clip, ln rho beyond +-30
    e[4] = (np.inf, 1.0)
    e[5] = (-1.0, 1.0)  # ln of a negative: NaN
    return e


@pytest.mark.parametrize("with_last", [False, True])
@pytest.mark.parametrize("extra", [(False, False), (True, False), (False, True), (True, True)])
def test_the_observations_are_spaces_observe(extra, with_last):
    rng = np.random.default_rng(3)
    n = 40
    e = _energies(rng, n)
    desired = rng.uniform(0.1, 10.0, n)
    command = rng.uniform(-1.0, 1.0, (n, 2))
    cfg = sp.ObservationConfig(*extra)
    last = rng.uniform(-1, 1, (n, cfg.size)).astype(np.float32) if with_last else None
    with np.errstate(invalid="ignore"):
        want = sp.observe(cfg, e, desired, command, last)
    got = np.empty((n, cfg.size), dtype=np.float32)
    sk.observe_into(e, desired, command, last if with_last else got[:0], *extra, sp.LN_RHO_MAX,
                    sp.ENERGY_RATIO_MAX, sp.ENERGY_MAX, got)  # fmt: skip
    assert np.array_equal(np.isnan(got), np.isnan(want))
    # NumPy's log may be a vectorized one a few ulp from the C library's: equal to float32
    # rounding
    np.testing.assert_allclose(got, want, rtol=2e-7, atol=0)
    if with_last:
        np.testing.assert_array_equal(got[0], last[0])


def test_the_rewards_ends_and_truth_are_spaces_reward_and_world_truth():
    rng = np.random.default_rng(4)
    n = 64
    pose = np.column_stack([rng.uniform(0, 8, n), rng.uniform(0, 6, n),
                            rng.uniform(-7, 7, n)])  # fmt: skip
    source = np.column_stack([rng.uniform(0, 8, n), rng.uniform(0, 6, n), np.full(n, 1.2)])
    status = rng.choice([RUNNING, COLLISION, TIMEOUT], n)
    ended = rng.random(n) < 0.2
    steps = rng.integers(0, 1000, n)
    limit, dt, d_star, bw, wp, offset = 800, 0.05, 1.0, 0.5, 10.0, 0.07
    out = [np.empty(n), np.empty(n, bool), np.empty(n, bool), np.empty(n), np.empty(n)]
    n_end = sk.outcomes_into(pose, source, offset, status, COLLISION, TIMEOUT, ended, steps,
                             limit, dt, d_star, bw, wp, *out)  # fmt: skip
    reward, terminated, truncated, distance, bearing = out
    # the NumPy forms, as the environment computed them before
    th = pose[:, 2]
    mx, my = pose[:, 0] + offset * np.cos(th), pose[:, 1] + offset * np.sin(th)
    dx, dy = source[:, 0] - mx, source[:, 1] - my
    b = np.arctan2(dy, dx) - th
    b = np.arctan2(np.sin(b), np.cos(b))
    st = np.where(ended, 0, status)
    want_r = sp.reward(sp.RewardConfig(bw, wp), np.hypot(dx, dy), b, st == COLLISION, d_star,
                       dt, (limit - steps) * dt)  # fmt: skip
    want_r[ended] = 0.0
    np.testing.assert_array_equal(terminated, st == COLLISION)
    np.testing.assert_array_equal(truncated, st == TIMEOUT)
    assert n_end == int(np.count_nonzero((st == COLLISION) | (st == TIMEOUT)))
    assert terminated.any() and truncated.any() and ended.any()
    np.testing.assert_allclose(distance, np.hypot(dx, dy), rtol=1e-14)
    np.testing.assert_allclose(bearing, b, rtol=0, atol=1e-13)
    assert np.all(np.abs(bearing) <= np.pi)
    np.testing.assert_allclose(reward, want_r, rtol=1e-12, atol=1e-15)
    assert np.all(reward[ended] == 0.0) and np.any(reward < -wp)  # a wall hit pays


def test_actions_are_clipped_zeroed_when_ended_and_refused_when_not_finite():
    a = np.array([[0.3, -2.0], [9.0, 0.5], [-0.1, 0.1]])
    ended = np.array([False, False, True])
    out = np.empty((3, 2))
    assert sk.actions_into(a, 0.5, 1.0, ended, out)
    np.testing.assert_array_equal(out, [[0.3, -1.0], [0.5, 0.5], [0.0, 0.0]])
    a[1, 1] = np.nan
    assert not sk.actions_into(a, 0.5, 1.0, ended, out)
    venv = gymnasium.make_vec(ag.ENV_ID, num_envs=3, vectorization_mode="vector_entry_point",
                              mode="fast")  # fmt: skip
    venv.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        venv.step(a)


def test_a_vector_step_gives_the_numpy_forms_on_the_world_it_stepped():
    venv = gymnasium.make_vec(ag.ENV_ID, num_envs=16, vectorization_mode="vector_entry_point",
                              mode="fast", include_energies=True, include_command=True,
                              ranges={"start_x": (0.3, 7.7), "start_y": (0.3, 5.7),
                                      "start_theta": (-3.1, 3.1)})  # fmt: skip
    obs, _ = venv.reset(seed=5)
    rng = np.random.default_rng(5)
    w = venv.unwrapped.world
    seen_end = False
    for _ in range(400):
        a = rng.uniform(-2.0, 2.0, (16, 2))  # beyond the limits: clipped
        a[:, 0] = np.abs(a[:, 0])  # forwards, so that robots reach the walls
        was_ended = venv.unwrapped._autoreset.copy()
        prev_obs = obs
        obs, r, term, trunc, info = venv.step(a)
        lim = np.array(venv.unwrapped.limits)
        want_cmd = np.where(was_ended[:, None], 0.0, np.clip(a, -lim, lim))
        cfg = venv.unwrapped.obs_config
        with np.errstate(invalid="ignore", divide="ignore"):
            want_obs = sp.observe(cfg, w.energies, w.desired_energy, want_cmd, prev_obs)
        np.testing.assert_allclose(obs, want_obs, rtol=2e-7)
        truth = w.truth()
        np.testing.assert_allclose(info["distance"], truth["distance"], rtol=1e-14)
        np.testing.assert_allclose(info["bearing"], truth["bearing"], atol=1e-13)
        np.testing.assert_array_equal(info["pose"], truth["pose"])
        assert np.all(r[was_ended] == 0.0) and not (term | trunc)[was_ended].any()
        seen_end |= bool((term | trunc).any())
    assert seen_end  # wall hits, and the autoreset after them
