"""Random streams in the manner of scientific-python SPEC 7: no global state, ever."""

from __future__ import annotations

import numpy as np

__all__ = ["RngLike", "as_rng"]

RngLike = np.random.Generator | np.random.SeedSequence | int | None


def as_rng(seed_or_rng: RngLike = None) -> np.random.Generator:
    """Return a Generator: pass a Generator through, wrap anything else.

    ``None`` gives fresh OS entropy, an int or SeedSequence a reproducible stream
    (``np.random.default_rng``). The global NumPy state is never used.
    """
    if isinstance(seed_or_rng, np.random.Generator):
        return seed_or_rng
    if isinstance(seed_or_rng, bool):
        raise ValueError("seed must be an int, SeedSequence, Generator or None, not a bool")
    try:
        return np.random.default_rng(seed_or_rng)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"invalid seed or rng: {seed_or_rng!r} ({exc})") from exc
