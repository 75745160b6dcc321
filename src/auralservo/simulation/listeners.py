"""What the robot hears: listeners turn poses into the two window energies.

A listener is anything with ``reset(rng)`` and ``hear(t, mics_xyz, source_xyz, facing)``
returning (E_left, E_right). The free-field listener below implements eqs. (7)-(8); the
acoustic engines of :mod:`auralservo.acoustics` plug in through the same protocol.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np

from ..acoustics.directivity import Directivity, Omnidirectional, emission_gain
from ..sensing.energies import StreamingEnergyEstimator

if TYPE_CHECKING:
    from ..acoustics.energy_engine import EnergyEngine
    from ..acoustics.signal_engine import SignalEngine

__all__ = [
    "Listener",
    "FreeFieldListener",
    "SignalListener",
    "EnergyListener",
    "GatedListener",
    "source_gate",
]


class Listener(Protocol):
    def reset(self, rng: np.random.Generator) -> None: ...

    def hear(
        self, t: float, mics_xyz: np.ndarray, source_xyz: np.ndarray, facing: float
    ) -> tuple[float, float]: ...


@dataclass
class FreeFieldListener:
    """Free-field energies E_i = P D(theta)^2 / l_i^2 (eqs. 7-8), with optional fluctuation.

    ``dof`` is the number of degrees of freedom of the window energy (about 2BT for a
    band B and window T); each energy is multiplied by an independent Gamma(dof/2, 2/dof)
    draw, of mean 1 and coefficient of variation sqrt(2/dof). ``None`` gives exact energies.
    ``noise_power`` adds a constant noise floor to both channels.
    """

    power: float = 1.0
    directivity: Directivity = Omnidirectional()
    dof: float | None = None
    noise_power: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.power) and self.power > 0):
            raise ValueError(f"power must be finite and > 0, got {self.power}")
        if self.dof is not None and not (math.isfinite(self.dof) and self.dof > 0):
            raise ValueError(f"dof must be finite and > 0, got {self.dof}")
        if not (math.isfinite(self.noise_power) and self.noise_power >= 0):
            raise ValueError(f"noise_power must be finite and >= 0, got {self.noise_power}")
        self._rng = np.random.default_rng(0)

    def reset(self, rng: np.random.Generator) -> None:
        self._rng = rng

    def expected(self, mics_xyz: np.ndarray, source_xyz: np.ndarray, facing: float) -> np.ndarray:
        """Expected energies (E_left, E_right) without fluctuation."""
        mics_xyz = np.asarray(mics_xyz, dtype=float)
        source_xyz = np.asarray(source_xyz, dtype=float)
        dist_sq = np.sum((mics_xyz - source_xyz) ** 2, axis=1)
        gain = emission_gain(self.directivity, source_xyz, facing, mics_xyz)
        return self.power * gain**2 / dist_sq + self.noise_power

    def hear(
        self, t: float, mics_xyz: np.ndarray, source_xyz: np.ndarray, facing: float
    ) -> tuple[float, float]:
        e = self.expected(mics_xyz, source_xyz, facing)
        if self.dof is not None:
            e = e * self._rng.gamma(0.5 * self.dof, 2.0 / self.dof, size=2)
        return float(e[0]), float(e[1])


class SignalListener:
    """The signal-level engine behind the :class:`Listener` protocol.

    Each :meth:`hear` renders the next ``block`` samples of two-channel audio at the
    current poses (time-varying convolution in :class:`~.acoustics.signal_engine.SignalEngine`)
    and feeds them to the same :class:`~.audio.StreamingEnergyEstimator` a live robot runs;
    it returns the latest window's energies. The first call after :meth:`reset` renders one
    extra window first, so that every reading covers a full window.

    ``make_engine(rng)`` builds a fresh engine for a run; ``expected`` gives the noise-free
    expected energies (for setting a noise floor from an SNR).
    """

    def __init__(
        self,
        make_engine: Callable[[np.random.Generator], SignalEngine],
        block: int,
        estimator: StreamingEnergyEstimator | None = None,
        expected: Callable[[np.ndarray, np.ndarray, float], np.ndarray] | None = None,
    ) -> None:
        if block <= 0:
            raise ValueError(f"block must be > 0 samples, got {block}")
        self._make_engine = make_engine
        self.block = int(block)
        self.estimator = estimator or StreamingEnergyEstimator(hop=1)
        self._expected = expected
        self.engine: SignalEngine | None = None
        self._t0 = 0.0

    def reset(self, rng: np.random.Generator) -> None:
        self.engine = self._make_engine(rng)
        self.estimator.reset()
        self._t0 = 0.0

    def hear(
        self, t: float, mics_xyz: np.ndarray, source_xyz: np.ndarray, facing: float
    ) -> tuple[float, float]:
        if self.engine is None:
            raise RuntimeError("call reset(rng) before hear()")
        n = self.block
        if self.estimator.latest is None:
            n += self.estimator.window_length
        audio = self.engine.render(self._t0, n, source_xyz, facing, mics_xyz)
        self._t0 += n / self.engine.fs
        self.estimator.update(audio, fs=self.engine.fs)
        reading = self.estimator.latest
        return reading.e_left, reading.e_right

    def expected(self, mics_xyz: np.ndarray, source_xyz: np.ndarray, facing: float) -> np.ndarray:
        if self._expected is None:
            raise NotImplementedError("this SignalListener was built without expected energies")
        return self._expected(mics_xyz, source_xyz, facing)


class EnergyListener:
    """The fast energy-domain engine behind the :class:`Listener` protocol (no waveforms).

    The engine is built at the first :meth:`reset` and reseeded at the next ones, which
    gives the same draws as a new engine without recomputing the image sources.
    """

    def __init__(self, make_engine: Callable[[np.random.Generator], EnergyEngine]) -> None:
        self._make_engine = make_engine
        self.engine: EnergyEngine | None = None
        self._reference: EnergyEngine | None = None  # built on the first expected() call

    def reset(self, rng: np.random.Generator) -> None:
        if self.engine is None:
            self.engine = self._make_engine(rng)
        else:
            self.engine.reseed(rng)

    def hear(
        self, t: float, mics_xyz: np.ndarray, source_xyz: np.ndarray, facing: float
    ) -> tuple[float, float]:
        if self.engine is None:
            raise RuntimeError("call reset(rng) before hear()")
        e_left, e_right = self.engine.energies(source_xyz, facing, mics_xyz, t)
        return float(e_left), float(e_right)

    def expected(self, mics_xyz: np.ndarray, source_xyz: np.ndarray, facing: float) -> np.ndarray:
        if self._reference is None:
            self._reference = self._make_engine(np.random.default_rng(0))
        return np.asarray(self._reference.mean_energies(source_xyz, facing, mics_xyz), dtype=float)


def source_gate(onset: float = 0.0, on: float = 0.0, off: float = 0.0) -> Callable[[float], bool]:
    """``gate(t)``: whether the source sounds at time t. Silent before ``onset``; then on for
    ``on`` seconds and off for ``off`` seconds in turn (``on = 0``: on for good)."""
    for name, v in (("onset", onset), ("on", on), ("off", off)):
        if not (math.isfinite(v) and v >= 0):
            raise ValueError(f"gate {name} must be finite and >= 0, got {v}")
    cycle = on + off

    def gate(t: float) -> bool:
        if t < onset:
            return False
        if on == 0 or off == 0:
            return True
        return (t - onset) % cycle < on

    return gate


class GatedListener:
    """A source that falls silent: ``active`` is heard while ``gate(t)``, ``silent`` (the
    same scene without the source: the ambient noise only) otherwise. Each is reseeded
    from its own stream of the run's generator."""

    def __init__(self, active: Listener, silent: Listener, gate: Callable[[float], bool]):
        self.active, self.silent, self.gate = active, silent, gate

    def reset(self, rng: np.random.Generator) -> None:
        a, b = rng.spawn(2)
        self.active.reset(a)
        self.silent.reset(b)

    def hear(
        self, t: float, mics_xyz: np.ndarray, source_xyz: np.ndarray, facing: float
    ) -> tuple[float, float]:
        listener = self.active if self.gate(t) else self.silent
        return listener.hear(t, mics_xyz, source_xyz, facing)
