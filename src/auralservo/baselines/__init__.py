"""Baselines to compare the aural servo with: the classic localize-then-move pipeline."""

from .astolfi import AstolfiGains, astolfi_command
from .doa import bearing_candidates, front_back_from_probe, itd_to_sine
from .pipeline import LocalizeThenMove, PipelineSettings
from .ranging import range_from_energy

__all__ = [
    "AstolfiGains",
    "astolfi_command",
    "bearing_candidates",
    "front_back_from_probe",
    "itd_to_sine",
    "LocalizeThenMove",
    "PipelineSettings",
    "range_from_energy",
]
