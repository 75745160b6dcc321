"""The desired-features file written by ``auralservo teach`` and read by ``run``/``replay``.

A small TOML file: rho* and E* (eq. 40's s*), their window-to-window spread at the desired
pose, and what they were measured with (device, channels, rate, microphone geometry, the
energies' sensing band), so a run on other hardware is noticed and the run reads its
energies over the band E* was taught in.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import tomli_w

from ..core.geometry import MicPair
from ..core.paper import SAMPLE_RATE
from ..sensing.preemphasis import SensingBand

__all__ = ["DesiredFeatures", "DesiredFileError", "load_desired", "save_desired"]


class DesiredFileError(ValueError):
    """A desired-features file that is missing, unreadable or has a bad key."""


@dataclass(frozen=True)
class DesiredFeatures:
    """rho* = E_right / E_left and E* = (E_left + E_right) / 2 taught at the desired pose."""

    rho: float
    energy: float
    rho_spread: float = 0.0  # standard deviation over the taught windows
    energy_spread: float = 0.0
    windows: int = 0
    seconds: float = 0.0
    device: str = ""
    channels: tuple[int, int] = (0, 1)
    samplerate: int = SAMPLE_RATE
    mics: MicPair = field(default_factory=MicPair)
    preemphasis: float = 0.0  # the sensing band E* was taught in (sensing/preemphasis.py)
    highpass: float = 0.0
    highpass_order: int = 2

    @property
    def band(self) -> SensingBand:
        """The sensing band the energies were taught in; the run reads them over it."""
        return SensingBand(self.preemphasis, self.highpass, self.highpass_order)

    def __post_init__(self) -> None:
        try:
            self.band  # noqa: B018 - validates preemphasis, highpass, highpass_order
        except (TypeError, ValueError) as exc:
            raise DesiredFileError(str(exc)) from None
        for name in ("rho", "energy"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise DesiredFileError(f"{name} must be a finite number > 0, got {value!r}")
        for name in ("rho_spread", "energy_spread", "seconds"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
                raise DesiredFileError(f"{name} must be a finite number >= 0, got {value!r}")

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["channels"] = list(self.channels)
        d["mics"] = {"spacing": self.mics.spacing, "offset": self.mics.offset,
                     "height": self.mics.height}  # fmt: skip
        return d


_KEYS = {f for f in DesiredFeatures.__dataclass_fields__}


def save_desired(desired: DesiredFeatures, path: str | Path) -> Path:
    """Write ``desired`` to ``path`` as TOML."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = "# auralservo desired features, written by `auralservo teach`\n"
    path.write_text(text + tomli_w.dumps(desired.to_dict()))
    return path


def load_desired(path: str | Path) -> DesiredFeatures:
    """Read a desired-features file; errors name the file and the key."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise DesiredFileError(f"desired: no such file {str(path)!r}") from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise DesiredFileError(f"desired: cannot read {str(path)!r}: {exc}") from None
    unknown = sorted(set(data) - _KEYS)
    if unknown:
        raise DesiredFileError(f"{path}: unknown key(s) {unknown}")
    for key in ("rho", "energy"):
        if key not in data:
            raise DesiredFileError(f"{path}: missing key {key!r}")
    try:
        mics = data.pop("mics", {})
        if not isinstance(mics, dict):
            raise DesiredFileError("mics must be a table with spacing, offset, height")
        channels = data.pop("channels", [0, 1])
        if (not isinstance(channels, list) or len(channels) != 2
                or not all(isinstance(c, int) for c in channels)):  # fmt: skip
            raise DesiredFileError(f"channels must be two integers, got {channels!r}")
        return DesiredFeatures(**data, channels=(channels[0], channels[1]), mics=MicPair(**mics))
    except (TypeError, ValueError) as exc:
        raise DesiredFileError(f"{path}: {exc}") from None
