"""BatchedWorld.reset_robots(streams=...): robots given equal episode streams draw the same
episodes and hear the same windows (common random numbers); bad streams are refused."""

import numpy as np
import pytest

from auralservo.batched import BatchedWorld
from auralservo.experiments.schema import load_scenario

RANGES = {"start_x": (3.5, 6.5), "start_y": (1.5, 4.5), "start_theta": (2.6, 3.7)}


def _world(n: int = 4) -> BatchedWorld:
    world = BatchedWorld(load_scenario("paper-positioning"), n, ranges=RANGES, mode="fast")
    world.reset(5)
    return world


def test_robots_given_equal_streams_draw_and_hear_the_same():
    world = _world()
    assert len({ep.start for ep in world.episodes}) == 4  # distinct to begin with
    ss = world.streams[1]
    fresh = np.random.SeedSequence(ss.entropy, spawn_key=ss.spawn_key)
    world.reset_robots(np.array([0, 2, 3]), streams=[fresh, fresh, fresh])  # one object
    assert world.episodes[0] == world.episodes[2] == world.episodes[3]
    assert world.episodes[0] == world.episodes[1]  # robot 1's first episode, drawn again
    cmd = np.tile([0.1, 0.2], (4, 1))
    for _ in range(5):
        world.step(cmd)
    np.testing.assert_array_equal(world.energies[0], world.energies[2])
    np.testing.assert_array_equal(world.energies[0], world.energies[1])
    # the stream given is copied, not consumed
    assert fresh.n_children_spawned == 0


def test_streams_must_match_the_robots_and_be_seed_sequences():
    world = _world()
    with pytest.raises(ValueError, match="streams"):
        world.reset_robots(np.array([0, 1]), streams=[np.random.SeedSequence(1)])
    with pytest.raises(TypeError, match="SeedSequence"):
        world.reset_robots(np.array([0]), streams=[7])
