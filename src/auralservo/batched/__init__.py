"""N robots at once: the batched world (numba, parallel over robots) and the batched law.

Importing this package makes numba prefer its OpenMP threading layer, then ``workqueue``
(then TBB), unless the user chose one (``NUMBA_THREADING_LAYER``), and sets OpenMP's wait
policy to passive unless set (``OMP_WAIT_POLICY``): spinning worker threads were seen to
collapse the throughput when the other core is busy. OpenMP's sleeping workers started
again faster than ``workqueue``'s on a virtual machine where those took milliseconds
(README, Throughput). Set the number of threads with ``numba.set_num_threads``; with one
thread the world and the law run on the calling thread, in kernels that start no parallel
region.

GNU OpenMP is not fork-safe: numba ends (SIGTERM) a forked child that starts a parallel
region on the OpenMP layer its parent loaded. So a child forked (``os.fork``,
multiprocessing's ``fork`` start method) from a process that loaded that layer is set to
one numba thread in its forking thread: its worlds and laws run there, on the serial
kernels. A child that wants threads should be started with ``spawn`` or ``forkserver``,
or the parent should choose ``NUMBA_THREADING_LAYER=workqueue``.
"""

from __future__ import annotations

import os

import numba

if "NUMBA_THREADING_LAYER" not in os.environ:
    numba.config.THREADING_LAYER_PRIORITY = ["omp", "workqueue", "tbb"]
    numba.config.THREADING_LAYER = "default"  # the first of those that loads
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")


def _one_thread_after_fork() -> None:
    """In a forked child: one numba thread if the parent loaded the OpenMP layer (above)."""
    try:
        layer = numba.threading_layer()
    except ValueError:  # the parent loaded no layer: the child may load its own
        return
    if layer == "omp":
        numba.set_num_threads(1)


os.register_at_fork(after_in_child=_one_thread_after_fork)

from .episodes import Episode, EpisodeRanges  # noqa: E402
from .law import PAPERS_LAW, BatchedServo  # noqa: E402
from .world import COLLISION, MODES, RUNNING, TIMEOUT, BatchedWorld, BatchStatus  # noqa: E402

__all__ = [
    "BatchedWorld",
    "BatchedServo",
    "PAPERS_LAW",
    "BatchStatus",
    "Episode",
    "EpisodeRanges",
    "MODES",
    "RUNNING",
    "COLLISION",
    "TIMEOUT",
]
