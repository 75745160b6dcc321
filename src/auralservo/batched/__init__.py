"""N robots at once: the batched world (numba, parallel over robots) and the batched law.

Importing this package sets numba's threading layer to ``workqueue`` unless the user chose
one (``NUMBA_THREADING_LAYER``), and OpenMP's wait policy to passive unless set
(``OMP_WAIT_POLICY``): spinning worker threads were seen to collapse the throughput when
the other core is busy. Set the number of threads with ``numba.set_num_threads``.
"""

from __future__ import annotations

import os

import numba

if "NUMBA_THREADING_LAYER" not in os.environ:
    numba.config.THREADING_LAYER = "workqueue"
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
