"""Objects built by kind name, as TOML scenario files describe them."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

__all__ = ["kind_class", "build_kind"]


def kind_class(registry: Mapping[str, type], what: str, kind: Any, params: Mapping) -> type:
    """The dataclass registered for ``kind``, once ``params`` are checked against its fields.

    Raises ValueError naming the unknown kind or parameters and listing the valid ones.
    """
    if not isinstance(kind, str) or kind.lower() not in registry:
        raise ValueError(
            f"unknown {what} kind {kind!r}; valid kinds: {', '.join(sorted(registry))}"
        )
    cls = registry[kind.lower()]
    valid = [f.name for f in dataclasses.fields(cls) if f.init]
    bad = sorted(set(params) - set(valid))
    if bad:
        raise ValueError(
            f"unknown parameter(s) {', '.join(map(repr, bad))} for {what} kind {kind!r}; "
            f"valid parameters: {', '.join(valid) if valid else '(none)'}"
        )
    return cls


def build_kind(registry: Mapping[str, type], what: str, kind: Any, params: Mapping) -> Any:
    """``kind_class(...)(**params)``."""
    return kind_class(registry, what, kind, params)(**params)
