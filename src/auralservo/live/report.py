"""What every published command carries: the report seen by outputs and logs."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from ..core.law import Command

__all__ = ["Report", "status_line"]


@dataclass(frozen=True)
class Report:
    """One published command and the state it came from.

    ``t`` is seconds since the run started (monotonic clock; the audio clock on replay).
    ``reason`` is why the robot is being stopped ("" while it may move). ``loop_ms`` is the
    time from the arrival of the audio block that completed the window to this publish
    (NaN for a heartbeat, which re-publishes without a new window). ``itd`` is the
    window's ITD in seconds (NaN when the task does not measure it).
    """

    t: float
    command: Command
    status: str
    reason: str = ""
    e_left: float = math.nan
    e_right: float = math.nan
    features: tuple[float, ...] = ()
    errors: tuple[float, ...] = ()
    gain: float = math.nan
    loop_ms: float = math.nan
    fresh: bool = False  # True when this publish follows a new energy window
    lost: dict[str, float] = field(default_factory=dict)
    itd: float = math.nan

    def as_dict(self) -> dict:
        """A JSON-ready dict (NaN written as None)."""

        def num(x: float) -> float | None:
            return None if not math.isfinite(x) else x

        return {
            "t": self.t,
            "features": [num(v) for v in self.features],
            "errors": [num(v) for v in self.errors],
            "command": {"u": self.command.u, "omega": self.command.omega},
            "status": self.status,
            "reason": self.reason,
            "energies": [num(self.e_left), num(self.e_right)],
            "itd": num(self.itd),
            "gain": num(self.gain),
            "loop_ms": num(self.loop_ms),
            "lost": dict(self.lost),
        }


def status_line(r: Report) -> str:
    """One terminal line: features, errors, command, loop time and lost audio."""
    feats = " ".join(f"{v:+.3f}" for v in r.features) or "-"
    errs = " ".join(f"{v:+.3f}" for v in r.errors) or "-"
    lost = r.lost
    state = r.reason or r.status
    loop = f"{r.loop_ms:5.2f}" if math.isfinite(r.loop_ms) else "  -  "
    return (
        f"t {r.t:7.2f}s  s [{feats}]  e [{errs}]  u {r.command.u:+.3f} w {r.command.omega:+.3f}"
        f"  loop {loop} ms  lost ovf {lost.get('overflow_flags', 0)} drop "
        f"{lost.get('dropped_frames', 0)} miss {lost.get('missing_frames', 0)}  {state}"
    )
