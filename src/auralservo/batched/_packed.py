"""The energy engine's packed per-zone arrays, read for the batched kernels.

The engine packs each zone for its compiled kernel at construction (``_Zone.par``,
``.img``, ``.g``, ``.wbv`` and the module's ``_KERNEL_TABLE``); this accessor reads them
as they are, so the batched world runs the engine's own physics on the engine's own tables.
"""

from __future__ import annotations

import numpy as np

from ..acoustics import energy_engine as _engine

__all__ = ["packed_zone"]


def packed_zone(engine: _engine.EnergyEngine) -> tuple[np.ndarray, ...]:
    """``(par, img, g, wbv, kern)`` of a one-zone engine that runs the compiled kernel.

    Raises ValueError for an engine with several zones, or whose source directivity the
    compiled kernel does not know (the engine then runs its NumPy reference).
    """
    zones = engine._zones
    if len(zones) != 1:
        raise ValueError(f"the batched world needs a one-zone engine, got {len(zones)} zones")
    if not engine._use_kernel:
        raise ValueError(
            f"the batched world needs a directivity the compiled kernel knows (omni or "
            f"first-order), got {engine.directivity!r}"
        )
    z = zones[0]
    arrays = (z.par, z.img, z.g, z.wbv, _engine._KERNEL_TABLE)
    return tuple(np.ascontiguousarray(a, dtype=np.float64) for a in arrays)
