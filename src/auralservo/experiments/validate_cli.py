"""The ``validate`` subcommand (registered without importing the simulators, so that every
other command starts as fast as before; see :mod:`.validate`)."""

from __future__ import annotations

import argparse
from typing import Any

__all__ = ["register"]


def register(subparsers: Any) -> None:
    """Add ``validate`` to the ``auralservo`` parser."""
    p = subparsers.add_parser(
        "validate", help="compare both engines with pyroomacoustics' full-order RIRs"
    )
    p.add_argument("--quick", action="store_true",
                   help="one room, 4 poses, no ground-truth calibration (about a minute)")
    p.add_argument("--seed", type=int, default=0, help="seed of the poses and signals")
    p.add_argument("--poses", type=int, help="poses per zone (default 8, quick 4)")
    p.add_argument("--bands", action="store_true",
                   help="the energy engine's octave-band and broadband modes against "
                        "pyroomacoustics' multi-band RIRs, rooms of named materials")
    p.set_defaults(handler=_run)  # fmt: skip


def _run(args: argparse.Namespace) -> int:
    if args.bands:
        from .validate_bands import run_command as run_bands

        return run_bands(args)
    from .validate import run_command

    return run_command(args)
