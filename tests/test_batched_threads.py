"""The batched world on two threads: the same numbers as on one, through numba's OpenMP
threading layer, which importing ``auralservo.batched`` asks for (README, Threads).

Each check runs in a child process, so that the threading layer it starts is its own."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

WORLD = r"""
import json, sys
import numpy as np
import numba
from auralservo.batched import PAPERS_LAW, BatchedServo, BatchedWorld
from auralservo.experiments.build import ScenarioBuild
from auralservo.experiments.schema import load_scenario

mode, n, name = sys.argv[1], int(sys.argv[2]), sys.argv[3]
ranges = {"start_x": (1.0, 7.0), "start_y": (1.0, 5.0), "start_theta": (-3.1, 3.1)}
scenario = load_scenario(name)
if name == "paper-following":  # the source sets off at once, at 1 m/s
    scenario = scenario.with_overrides(**{"source.trajectory": {
        "kind": "line", "start": [1.5, 3.0], "end": [6.5, 3.0], "speed": 1.0}})
if name == "intermittent-following":  # a gated source (silent before 1 s); the paper's law
    scenario = scenario.with_overrides(**PAPERS_LAW)
runs = {}
for threads in (1, 2):
    numba.set_num_threads(threads)
    world = BatchedWorld(scenario, n, ranges=ranges, mode=mode)
    world.reset(7)
    law = BatchedServo(ScenarioBuild(world.scenario).servo())
    cmd = np.zeros((n, 2))
    ended = 0
    for _ in range(25):
        law.commands(world.energies, world.desired_energy, out=cmd)
        cmd *= 3.0  # fast enough that some robots reach a wall
        world.step(cmd)
        done = np.flatnonzero(world.status != 0)
        ended += done.size
        if done.size:
            world.reset_robots(done)
    runs[threads] = {"pose": world.pose.tolist(), "energies": world.energies.tolist(),
                     "status": world.status.tolist(), "steps": world.steps.tolist(),
                     "ended": ended, "source": world.source.tolist()}
print(json.dumps({"layer": numba.threading_layer(), "runs": runs}))
"""

LAYER = r"""
import json
import numba
import numpy as np
import auralservo.batched  # noqa: F401
from numba import njit, prange

@njit(parallel=True)
def twice(x):
    for i in prange(x.size):
        x[i] *= 2.0

numba.set_num_threads(2)
x = np.ones(64)
twice(x)
print(json.dumps({"layer": numba.threading_layer(), "sum": float(x.sum()),
                  "priority": list(numba.config.THREADING_LAYER_PRIORITY)}))
"""


FORK = r"""
import json, os
import numba
import numpy as np
from auralservo.batched import BatchedServo, BatchedWorld
from auralservo.experiments.build import ScenarioBuild
from auralservo.experiments.schema import load_scenario

def run():
    world = BatchedWorld(load_scenario("paper-positioning"), 70, mode="fast",
                         ranges={"start_x": (1.0, 7.0), "start_theta": (-3.1, 3.1)})
    world.reset(3)
    law = BatchedServo(ScenarioBuild(world.scenario).servo())
    for _ in range(10):
        world.step(law.commands(world.energies, world.desired_energy))
    return world.pose.tolist()

numba.set_num_threads(2)
parent = run()  # parallel regions on the OpenMP layer
r, w = os.pipe()
pid = os.fork()
if pid == 0:  # the child steps a world again
    os.close(r)
    out = {"threads": numba.get_num_threads(), "pose": run()}
    os.write(w, json.dumps(out).encode())
    os._exit(0)
os.close(w)
data = b""
while chunk := os.read(r, 1 << 16):
    data += chunk
_, status = os.waitpid(pid, 0)
print(json.dumps({"layer": numba.threading_layer(), "status": status,
                  "child": json.loads(data) if data else None, "parent": parent,
                  "parent_threads": numba.get_num_threads()}))
"""


def _child(script: str, *args: str, **env: str) -> dict:
    full = dict(os.environ, NUMBA_NUM_THREADS="2")
    full.pop("NUMBA_THREADING_LAYER", None)
    full.update(env)
    out = subprocess.run([sys.executable, "-c", script, *args], check=True, capture_output=True,
                         text=True, env=full, timeout=900).stdout  # fmt: skip
    return json.loads(out.strip().splitlines()[-1])


@pytest.mark.parametrize(("mode", "name"), [("fast", "paper-positioning"),
                                           ("full", "paper-positioning"),
                                           ("full", "paper-following"),
                                           ("full", "intermittent-following")])  # fmt: skip
def test_two_threads_give_the_one_thread_numbers_through_openmp(mode, name):
    """Chunks are independent: two threads give the same bits as one, wall hits and new
    episodes included (130 robots: two full chunks and a partial one), a moving source
    and a gated one too."""
    got = _child(WORLD, mode, "130", name)
    assert got["layer"] == "omp"
    one, two = got["runs"]["1"], got["runs"]["2"]
    assert max(two["steps"]) > 0
    assert two["ended"] > 0  # some robots hit a wall and started a new episode
    moved = np.ptp(np.array(two["source"])[:, 0])
    assert (moved > 0.5) == (name == "paper-following")  # robots' sources at their own times
    for key in ("pose", "energies", "status", "steps", "ended", "source"):
        np.testing.assert_array_equal(np.array(two[key], dtype=float),
                                      np.array(one[key], dtype=float), err_msg=key)  # fmt: skip


def test_a_chosen_threading_layer_is_kept():
    """``NUMBA_THREADING_LAYER`` wins over the package's preference."""
    got = _child(LAYER, NUMBA_THREADING_LAYER="workqueue")
    assert got["layer"] == "workqueue"
    assert got["sum"] == 128.0
    default = _child(LAYER)
    assert default["layer"] == "omp"
    assert default["priority"][0] == "omp"


def test_a_child_forked_after_openmp_runs_its_worlds_on_one_thread():
    """numba ends a forked child that starts an OpenMP parallel region; the package sets
    such a child to one thread, so that it runs the serial kernels (the same numbers)."""
    got = _child(FORK)
    assert got["layer"] == "omp" and got["parent_threads"] == 2
    assert got["status"] == 0 and got["child"] is not None  # not ended by SIGTERM
    assert got["child"]["threads"] == 1
    assert got["child"]["pose"] == got["parent"]
