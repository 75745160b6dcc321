"""N robots at once: the batched world (numba, parallel over robots) and the batched law.

Importing this package makes numba prefer its OpenMP threading layer, then ``workqueue``
(then TBB), unless the user chose one (``NUMBA_THREADING_LAYER``), and sets OpenMP's wait
policy to passive unless set (``OMP_WAIT_POLICY``): spinning worker threads were seen to
collapse the throughput when the other core is busy. OpenMP's sleeping workers started
again faster than ``workqueue``'s on a virtual machine where those took milliseconds
(README, Throughput). GNU OpenMP is not fork-safe: a process that has run a batched
world on several threads should start its children with ``spawn`` or ``forkserver`` (numba
ends a forked child that would use it). Set the number of threads with
``numba.set_num_threads``; with one thread the world runs on the calling thread and starts
no threading layer.
"""

from __future__ import annotations

import os

import numba

if "NUMBA_THREADING_LAYER" not in os.environ:
    numba.config.THREADING_LAYER_PRIORITY = ["omp", "workqueue", "tbb"]
    numba.config.THREADING_LAYER = "default"  # the first of those that loads
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from .episodes import Episode, EpisodeRanges  # noqa: E402
from .law import BatchedServo  # noqa: E402
from .world import COLLISION, MODES, RUNNING, TIMEOUT, BatchedWorld, BatchStatus  # noqa: E402

__all__ = [
    "BatchedWorld",
    "BatchedServo",
    "BatchStatus",
    "Episode",
    "EpisodeRanges",
    "MODES",
    "RUNNING",
    "COLLISION",
    "TIMEOUT",
]
