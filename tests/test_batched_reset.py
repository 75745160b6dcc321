"""BatchedWorld's new episodes, all robots in one compiled call, are bit for bit those of
the per-robot reference path (``_start_reference``) on the stream chain
``SeedSequence(seed).spawn(n)[i].spawn(1)[0].spawn(2)``, in both modes, with rooms, SNRs
and start poses drawn."""

from __future__ import annotations

import math

import numpy as np
import pytest

from auralservo.batched import BatchedWorld, EpisodeRanges
from auralservo.batched.episodes import screen, validity
from auralservo.experiments.schema import load_scenario

WIDE = {"start_x": (1.0, 7.0), "start_y": (1.0, 5.0), "start_theta": (-math.pi, math.pi),
        "source_x": (1.0, 7.0), "source_y": (1.0, 5.0),
        "source_heading": (-math.pi, math.pi), "rt60": (0.3, 0.9),
        "snr_db": (10.0, 30.0)}  # fmt: skip
FIELDS = ("pose", "_heading", "source", "facing", "_fxy", "room", "par", "_noise", "rel_cov",
          "_grid", "normals", "cursor", "steps", "status", "desired_energy",
          "energies")  # fmt: skip


def _reference(world: BatchedWorld, seed: int, episodes: int) -> BatchedWorld:
    """The same world reset by the per-robot path: each robot's stream spawned, episode
    after episode, its draw by ``EpisodeRanges.draw`` and its start by _start_reference."""
    ref = BatchedWorld(world.scenario, world.n, ranges=world.ranges, mode=world.mode)
    ref.reset(seed)
    streams = np.random.SeedSequence(seed).spawn(world.n)
    for _ in range(episodes):
        for i in range(world.n):
            scene_ss, acoustic_ss = streams[i].spawn(1)[0].spawn(2)
            ep = ref.ranges.draw(np.random.default_rng(scene_ss), ref.base, ref._valid)
            ref._start_reference(i, ep, acoustic_ss)
        ref._observe(np.arange(world.n))
    return ref, streams


@pytest.mark.parametrize("mode", ["fast", "full"])
def test_batched_reset_is_bit_identical_to_the_per_robot_reference(mode):
    n, seed = 64, 11
    world = BatchedWorld(load_scenario("paper-positioning"), n, ranges=WIDE, mode=mode)
    world.reset(seed)
    world.reset_robots(np.arange(n))  # each robot's second episode
    ref, streams = _reference(world, seed, 2)
    assert (world._pending.size == n) == (mode == "full")  # the full mode's tables wait
    assert world.n_rooms > 1 and len({ep.snr_db for ep in world.episodes}) == n
    assert world.episodes == ref.episodes
    redrawn = sum(ep != world.ranges.propose(np.random.default_rng(st.spawn(1)[0].spawn(2)[0]),
                                             world.base)
                  for ep, st in zip(world.episodes, np.random.SeedSequence(seed).spawn(n)))
    assert redrawn > 5  # first tries rejected, drawn again from the same stream
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(world, name), getattr(ref, name), err_msg=name)
    assert np.isfinite(world.energies).all() and (world.rel_cov[:, :, 1] > 0).all()
    for a, b in zip(world.acoustic_seeds, ref.acoustic_seeds):
        assert a.spawn_key == b.spawn_key
        np.testing.assert_array_equal(a.generate_state(4), b.generate_state(4))
    for a, b in zip(world.streams, streams):  # the episode streams advanced as by spawn
        assert (a.entropy, a.spawn_key, a.n_children_spawned) == (
            b.entropy, b.spawn_key, b.n_children_spawned)


def test_a_seed_sequence_given_to_reset_is_spawned_as_before():
    root = np.random.SeedSequence(3)
    world = BatchedWorld(load_scenario("paper-positioning"), 3, ranges=WIDE)
    world.reset(root)
    assert root.n_children_spawned == 3
    assert [s.spawn_key for s in world.streams] == [(0,), (1,), (2,)]
    assert all(s.n_children_spawned == 1 for s in world.streams)


def test_episodes_given_must_match_the_robots():
    world = BatchedWorld(load_scenario("paper-positioning"), 2)
    world.reset(0)
    with pytest.raises(ValueError, match="episodes"):
        world.reset_robots(np.arange(2), episodes=[world.base])


def test_the_screen_never_passes_an_episode_validity_rejects():
    scenario = load_scenario("paper-positioning")
    ranges = EpisodeRanges({**WIDE, "start_x": (-0.2, 8.2), "source_y": (-0.2, 6.2)})
    base = BatchedWorld(scenario, 1).base
    rng = np.random.default_rng(2)
    eps = [ranges.propose(rng, base) for _ in range(3000)]
    for d in (0.5, 2.0):
        valid, clear = validity(scenario, d), screen(scenario, d)
        ok = np.array([valid(ep) for ep in eps])
        passed = clear(np.array([ep.start for ep in eps]), np.array([ep.source for ep in eps]),
                       np.array([ep.heading for ep in eps]))  # fmt: skip
        assert not (passed & ~ok).any()
        assert passed.sum() > 0.99 * ok.sum() and ok.sum() < 0.9 * len(eps)  # many to reject
