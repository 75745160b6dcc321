"""The energy-domain engine checked against the signal-level engine at random poses.

For each room a fresh signal-engine stream renders white noise at a static random pose,
and the last window (2560 samples) is measured as the feature code does; the energy
engine gives its expected energies and its predicted window fluctuation at the same pose.
The differences of the ILD, 10 log10(E_right / E_left), and of the energy, 10 log10 E_M,
both in dB, are collected over all poses.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..core.paper import WINDOW_LENGTH
from .directivity import Cardioid, Directivity
from .energy_engine import EnergyEngine
from .rooms import ShoeboxRoom
from .signal_engine import SignalEngine

__all__ = ["Setting", "DEFAULT_SETTINGS", "EngineComparison", "compare_engines"]

WINDOW = WINDOW_LENGTH
_HALF = np.array([[0.0, 0.155, 0.0], [0.0, -0.155, 0.0]])


@dataclass(frozen=True)
class Setting:
    """One room of the comparison, with its noise floor, self-noise, mismatch, directivity."""

    room: ShoeboxRoom
    noise_power: float = 0.0
    self_noise_power: float = 0.0
    gain_mismatch_db: float = 0.0
    directivity: Directivity | None = None


#: Rooms of RT60 0.2 to 0.9 s, with noise, self-noise, gain mismatch and cardioids.
DEFAULT_SETTINGS: tuple[Setting, ...] = (
    Setting(ShoeboxRoom((8.0, 6.0, 3.0), rt60=0.2)),
    Setting(ShoeboxRoom((5.0, 4.0, 2.7), rt60=0.45), 2e-3, directivity=Cardioid(0.5)),
    Setting(ShoeboxRoom((8.0, 6.0, 3.0), rt60=0.58), 1e-3, 1e-4, 1.5),
    Setting(ShoeboxRoom((10.0, 7.0, 3.2), rt60=0.75), directivity=Cardioid(0.6)),
    Setting(ShoeboxRoom((6.0, 5.0, 3.0), rt60=0.9), 5e-4, gain_mismatch_db=-1.0),
)


def _random_pose(rng: np.random.Generator, room: ShoeboxRoom):
    size = np.asarray(room.size)
    mid = rng.uniform([0.5, 0.5, 0.3], [size[0] - 0.5, size[1] - 0.5, 0.6])
    yaw = rng.uniform(-np.pi, np.pi)
    rot = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
    mics = mid + _HALF @ rot.T
    src = rng.uniform([0.4, 0.4, 0.5], [size[0] - 0.4, size[1] - 0.4, 1.8])
    return src, rng.uniform(-np.pi, np.pi), mics


def _features(e: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    e = np.atleast_2d(e)
    return 10 * np.log10(e[:, 1] / e[:, 0]), 10 * np.log10(e.mean(axis=1))


@dataclass(frozen=True)
class EngineComparison:
    """Per-pose differences (signal minus energy engine, dB) and predicted spreads."""

    ild_db: np.ndarray
    energy_db: np.ndarray
    predicted_ild_std_db: np.ndarray
    predicted_energy_std_db: np.ndarray
    rt60s: tuple[float, ...]
    max_order: int

    @property
    def n_poses(self) -> int:
        return int(self.ild_db.size)

    def summary(self) -> dict[str, float]:
        rms = lambda a: float(np.sqrt(np.mean(np.square(a))))  # noqa: E731
        return {
            "poses": self.n_poses,
            "max_order": self.max_order,
            "rt60_min_s": min(self.rt60s),
            "rt60_max_s": max(self.rt60s),
            "ild_mean_diff_db": float(self.ild_db.mean()),
            "ild_std_db": float(self.ild_db.std()),
            "ild_predicted_std_db": rms(self.predicted_ild_std_db),
            "energy_mean_diff_db": float(self.energy_db.mean()),
            "energy_std_db": float(self.energy_db.std()),
            "energy_predicted_std_db": rms(self.predicted_energy_std_db),
        }

    def __str__(self) -> str:
        s = self.summary()
        return (
            f"{s['poses']} poses, RT60 {s['rt60_min_s']:.2f}-{s['rt60_max_s']:.2f} s, "
            f"image order {s['max_order']}: ILD difference mean {s['ild_mean_diff_db']:+.3f} dB, "
            f"spread {s['ild_std_db']:.3f} dB (predicted {s['ild_predicted_std_db']:.3f}); "
            f"energy difference mean {s['energy_mean_diff_db']:+.3f} dB, spread "
            f"{s['energy_std_db']:.3f} dB (predicted {s['energy_predicted_std_db']:.3f})"
        )


def compare_engines(
    settings: Sequence[Setting] = DEFAULT_SETTINGS,
    poses_per_room: int = 50,
    max_order: int = 3,
    seed: int = 0,
    draws: int = 400,
) -> EngineComparison:
    """Compare the two engines at ``poses_per_room`` random static poses in each room."""
    seeds = np.random.SeedSequence(seed).spawn(2 + 2 * len(settings))
    signal = np.random.default_rng(seeds[0]).standard_normal(1 << 17)
    rng = np.random.default_rng(seeds[1])
    d_ild, d_em, z_ild, z_em = [], [], [], []
    for s, setting in enumerate(settings):
        kw = {
            "max_order": max_order,
            "noise_power": setting.noise_power,
            "self_noise_power": setting.self_noise_power,
            "gain_mismatch_db": setting.gain_mismatch_db,
            "directivity": setting.directivity,
        }
        se = SignalEngine(setting.room, signal, rng=np.random.default_rng(seeds[2 + 2 * s]), **kw)
        ee = EnergyEngine(setting.room, signal_power=float(np.mean(signal**2)),
                          rng=np.random.default_rng(seeds[3 + 2 * s]), **kw)  # fmt: skip
        for k in range(poses_per_room):
            src, facing, mics = _random_pose(rng, setting.room)
            se.reset()
            y = se.render(k * 0.0573, WINDOW, src, facing, mics)
            ild_s, em_s = _features(np.mean(y[-WINDOW:] ** 2, axis=0))
            stats = ee.statistics(src, facing, mics)
            ild_e, em_e = _features(stats.mean)
            ild_d, em_d = _features(ee.sample(stats, draws))
            d_ild.append(ild_s[0] - ild_e[0])
            d_em.append(em_s[0] - em_e[0])
            z_ild.append(np.std(ild_d))
            z_em.append(np.std(em_d))
    return EngineComparison(
        np.array(d_ild), np.array(d_em), np.array(z_ild), np.array(z_em),
        tuple(st.room.rt60 or 0.0 for st in settings), max_order,
    )  # fmt: skip
