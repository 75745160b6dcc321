"""The energy engine's octave-band mode against pyroomacoustics' own multi-band simulation.

The ground truth is pyroomacoustics' full-order image-source RIR of the same room, with
the same named materials (pyroomacoustics resamples them to its octave bands) and air
absorption, computed band by band and recombined by its octave filter bank (its RIR
high-pass on), convolved with the source signal and windowed by the robot's estimator
(:class:`~auralservo.sensing.energies.StreamingEnergyEstimator`), averaged over
``windows`` windows, as ``auralservo validate`` does for the broadband mode.  The energy
engine runs in both modes on the same poses: broadband (materials averaged over the
bands with equal weights, as before, and with the source's band shares as weights,
:func:`~auralservo.acoustics.bands.signal_band_powers`; air for white noise) and octave
bands (the source's measured spectrum, :func:`~auralservo.acoustics.bands.signal_spectrum`).
With ``signal=True`` the signal engine's octave-band mode runs too: rendered from the same
source samples as the ground truth and windowed alike, and its expected energies (the
source's spectrum through its band-summed RIRs) compared with the energy engine's band
mode, as ``auralservo validate`` compares the broadband engines.

The speech-shaped source has its syllabic modulation off here: a 4 Hz envelope makes a
second of windows a sample of the envelope rather than of the spectrum, and it is the
spectrum that the band mode is about.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import pyroomacoustics as pra
from scipy.signal import fftconvolve

from ..acoustics.bands import signal_band_powers, signal_spectrum
from ..acoustics.energy_engine import EnergyEngine
from ..acoustics.rooms import WALLS, ShoeboxRoom
from ..acoustics.signal_engine import SignalEngine
from ..acoustics.signals import PinkNoise, Signal, SpeechShapedNoise, WhiteNoise
from ..core.paper import SAMPLE_RATE, WINDOW_LENGTH
from .validate import Diffs, Zone, _poses, _windowed, pra_rirs

__all__ = [
    "BAND_ROOMS", "BAND_SIGNALS", "BandReport", "validate_bands", "format_bands", "run_command",
]  # fmt: skip

#: Rooms of named materials (frequency-dependent absorption).
BAND_ROOMS: dict[str, tuple[tuple[float, float, float], dict[str, str]]] = {
    "office 5 x 4 x 2.8 m": (
        (5.0, 4.0, 2.8),
        {"west": "brickwork", "east": "plasterboard", "south": "curtains_velvet",
         "north": "plasterboard", "floor": "carpet_cotton",
         "ceiling": "ceiling_perforated_gypsum_board"},
    ),
    "hall 8 x 6 x 3 m": (
        (8.0, 6.0, 3.0),
        {"west": "brickwork", "east": "brickwork", "south": "plasterboard",
         "north": "glass_window", "floor": "linoleum_on_concrete",
         "ceiling": "ceiling_perforated_gypsum_board"},
    ),
}  # fmt: skip

#: Source signals of the validation.
BAND_SIGNALS: dict[str, Signal] = {
    "white": WhiteNoise(),
    "pink": PinkNoise(),
    "speech-shaped": SpeechShapedNoise(modulation_depth=0.0),
}


@dataclass
class BandReport:
    """One room's level and ILD differences (dB) per signal and mode."""

    room: str
    rt60: float
    band_rt60s: tuple[float, ...]
    distances: list[float] = field(default_factory=list)
    broadband: dict[str, Diffs] = field(default_factory=dict)
    weighted: dict[str, Diffs] = field(default_factory=dict)
    octave: dict[str, Diffs] = field(default_factory=dict)
    #: the signal engine's band mode against the ground truth (``signal=True``)
    signal_octave: dict[str, Diffs] = field(default_factory=dict)
    #: the energy engine's band mode against the signal engine's (expected energies)
    energy_vs_signal: dict[str, Diffs] = field(default_factory=dict)


def _truth_rirs(room: ShoeboxRoom, materials: Mapping[str, str], src, mics) -> list:
    pr = pra.ShoeBox(list(room.size), fs=SAMPLE_RATE,
                     materials={w: pra.Material(materials[w]) for w in WALLS},
                     max_order=room.full_order, air_absorption=room.air_absorption)  # fmt: skip
    return pra_rirs(pr, src, mics)


def validate_bands(
    rooms: Sequence[str] | None = None,
    signals: Sequence[str] | None = None,
    n_poses: int = 6,
    windows: int = 20,
    seed: int = 0,
    signal: bool = False,
) -> list[BandReport]:
    """Both modes against the multi-band ground truth (module doc), per room and signal;
    ``signal``: the signal engine's band mode too."""
    names = list(BAND_ROOMS) if rooms is None else list(rooms)
    kinds = list(BAND_SIGNALS) if signals is None else list(signals)
    reports = []
    for i, name in enumerate(names):
        size, materials = BAND_ROOMS[name]
        room = ShoeboxRoom(size, materials=materials, name=name)
        rng = np.random.default_rng(seed + 11 * i)
        poses = _poses(Zone(name, size, room.effective_rt60), n_poses, rng)
        rep = BandReport(name, room.effective_rt60, room.band_rt60s)
        truths = [_truth_rirs(room, materials, src, mics) for src, mics, _ in poses]
        rep.distances = [float(np.linalg.norm(s - m.mean(axis=0))) for s, m, _ in poses]
        n = windows * WINDOW_LENGTH
        for kind in kinds:
            sig = BAND_SIGNALS[kind]
            length = max(len(h) for hs in truths for h in hs)
            x = sig.generate((n + length) / SAMPLE_RATE, SAMPLE_RATE, rng)
            power = float(np.mean(x**2))
            broad = EnergyEngine(room, signal_power=power)
            weighted_room = ShoeboxRoom(size, materials=materials, name=name,
                                        band_weights=tuple(signal_band_powers(sig)))  # fmt: skip
            weighted = EnergyEngine(weighted_room, signal_power=power)
            octave = EnergyEngine(room, signal_power=power, spectrum=signal_spectrum(sig))
            rep.broadband[kind], rep.weighted[kind], rep.octave[kind] = Diffs(), Diffs(), Diffs()
            engine = SignalEngine(room, x, bands="octave", rng=seed + 1) if signal else None
            if engine is not None:
                rep.signal_octave[kind], rep.energy_vs_signal[kind] = Diffs(), Diffs()
            for (src, mics, _), h_truth in zip(poses, truths, strict=True):
                m = x.size
                y = np.stack([fftconvolve(x, h)[m - n : m] for h in h_truth], 1)
                e_truth = _windowed(y, windows)
                e_octave = octave.mean_energies(src, 0.0, mics)
                rep.broadband[kind].add(broad.mean_energies(src, 0.0, mics), e_truth)
                rep.weighted[kind].add(weighted.mean_energies(src, 0.0, mics), e_truth)
                rep.octave[kind].add(e_octave, e_truth)
                if engine is not None:  # the same source samples as the ground truth
                    engine.reset()
                    y_sig = engine.render((m - n) / SAMPLE_RATE, n, src, 0.0, mics)
                    rep.signal_octave[kind].add(_windowed(y_sig, windows), e_truth)
                    rep.energy_vs_signal[kind].add(e_octave,
                                                   engine.expected_energies(src, 0.0, mics))
        reports.append(rep)
    return reports


def format_bands(reports: Sequence[BandReport]) -> str:
    """The reports as text tables."""
    lines = [f"  {'engine - ground truth (dB)':<54}{'level: mean':>12}{'std':>7}"
             f"{'max':>7}{'ILD: mean':>12}{'std':>7}{'max':>7}"]  # fmt: skip
    for r in reports:
        bands = " ".join(f"{t:.2f}" for t in r.band_rt60s)
        span = f"{min(r.distances):.1f}-{max(r.distances):.1f} m"
        lines.append(f"{r.room}: T30 {r.rt60:.2f} s (bands 125 Hz-16 kHz: {bands}), "
                     f"{len(r.distances)} poses {span}")  # fmt: skip
        for kind in r.octave:
            rows = [("energy, broadband, equal weights", r.broadband[kind]),
                    ("energy, broadband, spectrum-weighted", r.weighted[kind]),
                    ("energy, octave", r.octave[kind])]
            if kind in r.signal_octave:
                rows += [("signal, octave", r.signal_octave[kind]),
                         ("energy - signal, octave", r.energy_vs_signal[kind])]  # fmt: skip
            for mode, d in rows:
                s = d.stats()
                lines.append(
                    f"  {kind + ', ' + mode:<54}{s['level_mean']:+12.2f} {s['level_std']:6.2f} "
                    f"{s['level_max']:6.2f} {s['ild_mean']:+11.2f} {s['ild_std']:6.2f} "
                    f"{s['ild_max']:6.2f}"
                )
    return "\n".join(lines)


def run_command(args) -> int:
    """``auralservo validate --bands [--quick] [--poses N] [--seed S]``: print the table
    (quick: the office, 3 poses, 10 windows).  Exit status 2 for a bad argument."""
    if args.poses is not None and args.poses < 1:
        print("auralservo validate: error: --poses must be >= 1", flush=True)
        return 2
    rooms = list(BAND_ROOMS)[:1] if args.quick else None
    n = args.poses if args.poses is not None else (3 if args.quick else 6)
    reports = validate_bands(rooms, n_poses=n, windows=10 if args.quick else 20, seed=args.seed,
                             signal=True)  # fmt: skip
    print("energy and signal engines against pyroomacoustics' multi-band full-order RIRs "
          "(named materials, air on)")  # fmt: skip
    print(format_bands(reports))
    return 0
