"""The Gymnasium environments: Gymnasium's checker, seeding, rendering, pickling, the
vector entry point and its next-step autoreset, rewards and ground truth."""

from __future__ import annotations

import math
import pickle
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import auralservo.gym as ag
from auralservo.batched import Episode
from auralservo.gym import AuralServoEnv, AuralServoVectorEnv

RANGES = {"start_x": (1.0, 7.0), "start_y": (1.0, 5.0), "start_theta": (-math.pi, math.pi),
          "source_x": (1.0, 7.0), "source_y": (1.0, 5.0),
          "source_heading": (-math.pi, math.pi), "rt60": (0.3, 0.9),
         "snr_db": (10.0, 30.0)}  # fmt: skip
ACTIONS = np.random.default_rng(0).uniform([-0.5, -1.0], [0.5, 1.0], size=(40, 2))


def _rollout(env, seed, actions=ACTIONS):
    obs, info = env.reset(seed=seed)
    out = [obs]
    rewards = []
    for a in actions:
        obs, r, terminated, truncated, info = env.step(a)
        out.append(obs)
        rewards.append(r)
        if terminated or truncated:
            break
    return np.array(out), np.array(rewards), info


def test_importing_registers_the_environment_and_its_vector_entry_point():
    spec = gymnasium.spec(ag.ENV_ID)
    assert spec.entry_point == "auralservo.gym.env:AuralServoEnv"
    assert spec.vector_entry_point == "auralservo.gym.vector:AuralServoVectorEnv"
    env = gymnasium.make(ag.ENV_ID)
    assert isinstance(env.unwrapped, AuralServoEnv)
    venv = gymnasium.make_vec(ag.ENV_ID, num_envs=3, vectorization_mode="vector_entry_point")
    assert isinstance(venv, AuralServoVectorEnv) and venv.num_envs == 3
    assert venv.metadata["autoreset_mode"] == gymnasium.vector.AutoresetMode.NEXT_STEP


@pytest.mark.parametrize("extra", [{}, {"include_energies": True, "include_command": True}])
def test_the_environment_passes_gymnasiums_checker(extra):
    env = gymnasium.make(ag.ENV_ID, ranges=RANGES, render_mode="rgb_array", **extra).unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the checker's warnings too
        check_env(env)
    assert env.observation_space.shape == (2 + 2 * len(extra),)
    assert env.action_space.shape == (2,)
    np.testing.assert_allclose(env.action_space.high, [0.5, 1.0])


def test_two_environments_with_the_same_seed_give_the_same_rollout_and_other_seeds_differ():
    a, b = AuralServoEnv(ranges=RANGES), AuralServoEnv(ranges=RANGES)
    oa, ra, ia = _rollout(a, 7)
    ob, rb, ib = _rollout(b, 7)
    np.testing.assert_array_equal(oa, ob)
    np.testing.assert_array_equal(ra, rb)
    np.testing.assert_array_equal(ia["pose"], ib["pose"])
    oc, _, _ = _rollout(b, 8)
    assert not np.array_equal(oa[0], oc[0])


def test_a_seeded_rollout_repeats_on_the_same_environment():
    env = AuralServoEnv(ranges=RANGES)
    first = _rollout(env, 3)
    _rollout(env, 4)  # something else in between
    again = _rollout(env, 3)
    np.testing.assert_array_equal(first[0], again[0])
    np.testing.assert_array_equal(first[1], again[1])
    # unseeded resets continue the stream: a new episode, not the same again
    nxt, _ = env.reset()
    assert not np.array_equal(nxt, first[0][0])


def test_render_draws_the_room_the_source_and_the_path():
    env = AuralServoEnv(ranges=RANGES, render_mode="rgb_array")
    env.reset(seed=1)
    for a in ACTIONS[:10]:
        env.step(a)
    img = env.render()
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
    colours = {tuple(c) for c in img.reshape(-1, 3)[::7].tolist()}
    assert len(colours) > 20  # walls, path, source and axes, not a blank canvas
    red = (img[:, :, 0] > 180) & (img[:, :, 1] < 80) & (img[:, :, 2] < 80)
    assert red.any()  # the source
    assert AuralServoEnv().render() is None  # no render mode: nothing drawn


def test_the_environment_round_trips_through_pickle_mid_episode():
    env = AuralServoEnv(ranges=RANGES, include_command=True)
    env.reset(seed=5)
    for a in ACTIONS[:15]:
        env.step(a)
    twin = pickle.loads(pickle.dumps(env))
    for a in ACTIONS[15:30]:
        sa, sb = env.step(a), twin.step(a)
        np.testing.assert_array_equal(sa[0], sb[0])
        assert sa[1:4] == sb[1:4]
    np.testing.assert_array_equal(env.reset()[0], twin.reset()[0])  # the same stream


def test_ground_truth_and_reward_follow_their_definitions():
    env = AuralServoEnv()  # the scenario's own episode: source at (1.5, 3), heading 0
    obs, info = env.reset(seed=0)
    x, y, th = info["pose"]
    mx, my = x + 0.3 * math.cos(th), y + 0.3 * math.sin(th)
    assert info["distance"] == pytest.approx(math.hypot(1.5 - mx, 3.0 - my))
    b = math.atan2(3.0 - my, 1.5 - mx) - th
    assert info["bearing"] == pytest.approx(math.atan2(math.sin(b), math.cos(b)))
    assert 0.0 < obs[1] < 0.5  # 3.7 m from the source: well below E*
    obs, r, terminated, truncated, info = env.step([0.0, 0.0])
    want = -0.05 * (abs(info["distance"] - 0.8) / 0.8 + 0.5 * abs(info["bearing"]) / math.pi)
    assert r == pytest.approx(want) and not terminated and not truncated


def test_a_wall_hit_terminates_with_the_wall_penalty():
    env = AuralServoEnv(wall_penalty=7.0)
    ep = Episode((7.0, 3.0, 0.0), (1.5, 3.0), 0.0, 0.58, 20.0)  # facing the wall 1 m away
    obs, _ = env.reset(seed=0, options={"episode": ep})
    for _ in range(100):
        obs, r, terminated, truncated, info = env.step([0.5, 0.0])
        if terminated:
            break
    assert terminated and not truncated and info["reason"] == "collision"
    cost = abs(info["distance"] - 0.8) / 0.8 + 0.5 * abs(info["bearing"]) / math.pi
    left = 40.0 - env._world.time  # the time the crash cut off
    assert r == pytest.approx(-0.05 * cost - 7.0 - left * cost)
    assert np.isfinite(obs).all() and env.observation_space.contains(obs)


def test_episodes_are_truncated_at_the_scenarios_duration():
    sc = ag.env._load("paper-positioning", "energy").with_overrides(duration=1.0)
    env = AuralServoEnv(sc)
    env.reset(seed=0)
    ends = [env.step([0.0, 0.0])[3] for _ in range(20)]
    assert ends == [False] * 19 + [True]


def test_reset_options_choose_the_scenario_and_refuse_unknown_keys():
    env = AuralServoEnv()
    _, info = env.reset(seed=0, options={"scenario": "paper-orientation"})
    assert env.scenario.name == "paper-orientation"
    np.testing.assert_allclose(info["source"], [2.0, 3.0])
    with pytest.raises(ValueError, match="unknown reset options"):
        env.reset(options={"level": 2})
    with pytest.raises(ValueError, match="render_mode"):
        AuralServoEnv(render_mode="human")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step([math.nan, 0.0])


def test_the_vector_environment_autoresets_at_the_next_step():
    venv = AuralServoVectorEnv(4, ranges=RANGES)
    obs, info = venv.reset(seed=2)
    assert obs.shape == (4, 2) and venv.observation_space.contains(obs)
    # robot 0 drives into a wall at full speed; the others stand still
    ep = Episode((7.0, 3.0, 0.0), (1.5, 3.0), 0.0, 0.6, 20.0)
    venv.world.reset_robots([0], [ep])
    act = np.zeros((4, 2))
    act[0] = (0.5, 0.0)
    steps = 0
    while steps < 100:
        obs, r, terminated, truncated, info = venv.step(act)
        steps += 1
        if terminated[0]:
            break
    assert terminated[0] and not terminated[1:].any() and r[0] < -9.0
    start_before = [venv.world.episodes[i] for i in range(4)]
    obs, r, terminated, truncated, info = venv.step(act)  # the autoreset step
    assert r[0] == 0.0 and not terminated[0] and not truncated[0]
    assert venv.world.episodes[0] != start_before[0]
    assert venv.world.episodes[1:] == start_before[1:]
    assert venv.world.steps[0] == 0 and venv.world.steps[1] == steps + 1
    assert np.isfinite(obs).all() and venv.observation_space.contains(obs)


def test_two_vector_environments_with_the_same_seed_agree():
    a = gymnasium.make_vec(ag.ENV_ID, num_envs=8, vectorization_mode="vector_entry_point",
                           ranges=RANGES, mode="fast")  # fmt: skip
    b = gymnasium.make_vec(ag.ENV_ID, num_envs=8, vectorization_mode="vector_entry_point",
                           ranges=RANGES, mode="fast")  # fmt: skip
    oa, _ = a.reset(seed=4)
    ob, _ = b.reset(seed=4)
    np.testing.assert_array_equal(oa, ob)
    for act in ACTIONS[:20]:
        sa = a.step(np.tile(act, (8, 1)))
        sb = b.step(np.tile(act, (8, 1)))
        for x, y in zip(sa[:4], sb[:4]):
            np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize("name", ["paper-following", "paper-navigation", "freefield"])
def test_any_scenario_file_defines_episodes_moving_sources_and_zones_included(name):
    env = AuralServoEnv(name, ranges={"start_theta": (-0.2, 0.2)} if name == "freefield"
                        else None, render_mode="rgb_array")  # fmt: skip
    obs, info = env.reset(seed=0)
    first = info["source"].copy()
    for _ in range(120):  # 6 s: the moving sources start at 5 s
        obs, r, terminated, truncated, info = env.step([0.0, 0.0])
    assert env.observation_space.contains(obs) and math.isfinite(r)
    moves = name != "freefield"
    assert (not np.allclose(info["source"], first)) == moves  # the source walks on
    assert env.render().shape == (400, 480, 3)
    if moves:
        with pytest.raises(ValueError, match="moving source"):
            AuralServoEnv(name, ranges={"source_x": (1.0, 2.0)})


def test_the_vector_environment_follows_a_moving_source_in_the_full_mode():
    venv = gymnasium.make_vec(ag.ENV_ID, num_envs=3, vectorization_mode="vector_entry_point",
                              scenario="paper-following",
                              ranges={"start_y": (2.6, 3.4)})  # fmt: skip
    obs, info = venv.reset(seed=3)
    first = info["source"].copy()
    np.testing.assert_array_equal(first, np.tile([1.5, 3.0], (3, 1)))  # the line's start
    seen = {}
    for k in range(1, 141):  # 7 s: the source sets off at 5 s, at 0.15 m/s
        obs, r, terminated, truncated, info = venv.step(np.zeros((3, 2)))
        if k in (100, 140):
            seen[k] = info["distance"].copy()  # t = 5 s and 7 s
    assert venv.observation_space.contains(obs) and np.isfinite(r).all()
    np.testing.assert_allclose(info["source"][:, 0], 1.5 + 0.15 * 2.0, atol=1e-12)
    np.testing.assert_array_equal(info["source"][:, 1], 3.0)
    # standing still while the source walks 0.3 m away: the distance grows by nearly that
    grew = seen[140] - seen[100]
    assert ((grew > 0.2) & (grew < 0.3 + 1e-9)).all()
    with pytest.raises(ValueError, match="static source"):
        AuralServoVectorEnv(2, "paper-following", mode="fast")
    with pytest.raises(ValueError, match="moving source"):
        AuralServoVectorEnv(2, "paper-following", ranges={"source_heading": (0.0, 1.0)})


def test_a_gated_source_falls_silent_in_the_environment_as_in_a_run():
    # intermittent-following: silent before 1 s, then 1 s on and 1 s off in turn
    env = AuralServoEnv("intermittent-following")
    obs, _ = env.reset(seed=0)
    level = {True: [], False: []}
    for k in range(1, 81):  # 4 s, standing still
        obs, *_ = env.step([0.0, 0.0])
        t = k * env.dt
        level[t >= 1.0 and (t - 1.0) % 2.0 < 1.0].append(obs[1])  # E / E*
    on, off = np.median(level[True]), np.median(level[False])
    assert 0.2 < on < 5.0  # the source heard from its start, 0.9 m away
    assert off < 0.1 * on  # the ambient noise alone, 20 dB below the source at E*
    venv = AuralServoVectorEnv(3, "intermittent-following")  # the batched world: the same
    obs, _ = venv.reset(seed=0)
    level = {True: [], False: []}
    for k in range(1, 81):
        obs, *_ = venv.step(np.zeros((3, 2)))
        t = k * venv.world.dt
        level[t >= 1.0 and (t - 1.0) % 2.0 < 1.0].append(obs[:, 1])
    on, off = np.median(level[True], axis=0), np.median(level[False], axis=0)
    assert ((0.2 < on) & (on < 5.0)).all() and (off < 0.1 * on).all()


def _red_pixels(frame: np.ndarray) -> int:
    """Reddish pixels (the source is drawn in matplotlib's tab:red, 214 39 40; a thin
    line's antialiased pixels are paler)."""
    f = frame.astype(int)
    return int(((f[..., 0] - f[..., 1] > 60) & (f[..., 0] - f[..., 2] > 60)).sum())


def test_the_top_view_draws_a_moving_sources_path_so_far():
    from auralservo.gym.render import top_view

    env = AuralServoEnv("paper-following", render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(300):  # 15 s: the source has walked 1.5 m since 5 s
        env.step([0.0, 0.0])
    frame = env.render()
    rooms = [((0.0, 0.0), (8.0, 6.0))]
    bare = top_view(rooms, env._source, np.array(env._path), 0.30)
    assert _red_pixels(frame) > _red_pixels(bare) + 30  # the dashed trail, 1.5 m long
    venv = AuralServoVectorEnv(2, "paper-following", render_mode="rgb_array")
    venv.reset(seed=0)
    for _ in range(300):
        venv.step(np.zeros((2, 2)))
    frames = venv.render()
    bare = top_view(rooms, venv.world.source[0, :2], venv.world.pose[0][None], 0.30)
    assert _red_pixels(frames[0]) > _red_pixels(bare) + 30
    static = AuralServoEnv(render_mode="rgb_array")  # a static source: no trail drawn
    static.reset(seed=0)
    static.step([0.0, 0.0])
    drawn = static.render()
    assert _red_pixels(drawn) == _red_pixels(
        top_view(rooms, static._source, np.array(static._path), 0.30))
