"""What the robot hears: listeners turn poses into the two window energies.

A listener is anything with ``reset(rng)`` and ``hear(t, mics_xyz, source_xyz, facing)``
returning (E_left, E_right). The free-field listener below implements eqs. (7)-(8); the
acoustic engines of :mod:`auralservo.acoustics` plug in through the same protocol.

A listener may also give the ITD of the window it heard last, by ``last_itd() -> float``
(seconds, t_left - t_right; NaN when it has none). The three listeners here do: free field
and the energy engine from the direct path (plus, for the energy engine, a fluctuation
model, :mod:`auralservo.acoustics.itd`), the signal engine by GCC-PHAT on its audio.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np

from ..acoustics.directivity import Directivity, Omnidirectional, emission_gain
from ..acoustics.itd import ITDFluctuation
from ..core.interaction import SPEED_OF_SOUND
from ..sensing.energies import StreamingEnergyEstimator
from ..sensing.itd import ITDEstimator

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
    "listener_itd",
]

_NAN = float("nan")


class Listener(Protocol):
    def reset(self, rng: np.random.Generator) -> None: ...

    def hear(
        self, t: float, mics_xyz: np.ndarray, source_xyz: np.ndarray, facing: float
    ) -> tuple[float, float]: ...


def listener_itd(listener: object) -> float:
    """The ITD (s) of the window ``listener`` heard last; NaN if it gives none."""
    get = getattr(listener, "last_itd", None)
    return _NAN if get is None else float(get())


def _spacing(mics_xyz: np.ndarray) -> float:
    m = np.asarray(mics_xyz, dtype=float)
    return float(math.dist(m[0], m[1]))


@dataclass
class FreeFieldListener:
    """Free-field energies E_i = P D(theta)^2 / l_i^2 (eqs. 7-8), with optional fluctuation.

    ``dof`` is the number of degrees of freedom of the window energy (about 2BT for a
    band B and window T); each energy is multiplied by an independent Gamma(dof/2, 2/dof)
    draw, of mean 1 and coefficient of variation sqrt(2/dof). ``None`` gives exact energies.
    ``noise_power`` adds a constant noise floor to both channels. Its ITD is the direct
    path's, exact unless ``itd_fluctuation`` draws GCC-PHAT-like errors around it.
    """

    power: float = 1.0
    directivity: Directivity = Omnidirectional()
    dof: float | None = None
    noise_power: float = 0.0
    itd_fluctuation: ITDFluctuation | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.power) and self.power > 0):
            raise ValueError(f"power must be finite and > 0, got {self.power}")
        if self.dof is not None and not (math.isfinite(self.dof) and self.dof > 0):
            raise ValueError(f"dof must be finite and > 0, got {self.dof}")
        if not (math.isfinite(self.noise_power) and self.noise_power >= 0):
            raise ValueError(f"noise_power must be finite and >= 0, got {self.noise_power}")
        self._rng = np.random.default_rng(0)
        self._itd = _NAN

    def reset(self, rng: np.random.Generator) -> None:
        self._rng = rng
        self._itd = _NAN

    def last_itd(self) -> float:
        """The ITD (s) of the window heard last; NaN before the first."""
        return self._itd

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
        left, right = np.asarray(mics_xyz, dtype=float).tolist()
        src = np.asarray(source_xyz, dtype=float).tolist()
        tau = (math.dist(left, src) - math.dist(right, src)) / SPEED_OF_SOUND  # geometric_itd
        if self.itd_fluctuation is not None:
            direct = float(np.mean(e)) - self.noise_power
            q = direct / self.noise_power if self.noise_power > 0 else math.inf
            limit = _spacing(mics_xyz) / SPEED_OF_SOUND
            tau = self.itd_fluctuation.sample(tau, q, limit, self._rng)
        self._itd = tau
        return float(e[0]), float(e[1])


class SignalListener:
    """The signal-level engine behind the :class:`Listener` protocol.

    Each :meth:`hear` renders the next ``block`` samples of two-channel audio at the
    current poses (time-varying convolution in :class:`~.acoustics.signal_engine.SignalEngine`)
    and feeds them to the same :class:`~.audio.StreamingEnergyEstimator` a live robot runs;
    it returns the latest window's energies. The first call after :meth:`reset` renders one
    extra window first, so that every reading covers a full window.

    ``make_engine(rng)`` builds a fresh engine for a run; ``expected`` gives the noise-free
    expected energies (for setting a noise floor from an SNR). The ITD of each window is
    GCC-PHAT's on the same audio (:class:`~auralservo.sensing.itd.ITDEstimator`), over
    the same window as the energies.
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
        self._itd: ITDEstimator | None = None

    def reset(self, rng: np.random.Generator) -> None:
        self.engine = self._make_engine(rng)
        self.estimator.reset()
        self._t0 = 0.0
        self._itd = None

    def last_itd(self) -> float:
        """GCC-PHAT's ITD (s) of the window heard last; NaN before the first."""
        return _NAN if self._itd is None else self._itd.latest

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
        if self._itd is None:
            self._itd = ITDEstimator(self.engine.fs, _spacing(mics_xyz),
                                     self.estimator.window_length)  # fmt: skip
        self._itd.update(audio)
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

    Its ITD is the direct path's, drawn through ``itd_fluctuation`` (default: the model
    fitted to the signal engine's GCC-PHAT) from the window's direct-to-rest ratio, on a
    random stream of its own: the energies are the same with or without it.
    """

    def __init__(
        self,
        make_engine: Callable[[np.random.Generator], EnergyEngine],
        itd_fluctuation: ITDFluctuation | None = None,
    ) -> None:
        self._make_engine = make_engine
        self.engine: EnergyEngine | None = None
        self._reference: EnergyEngine | None = None  # built on the first expected() call
        self.itd_fluctuation = ITDFluctuation() if itd_fluctuation is None else itd_fluctuation
        self._itd_rng = np.random.default_rng(0)
        self._itd_args: tuple | None = None
        self._itd = _NAN

    def reset(self, rng: np.random.Generator) -> None:
        self._itd_rng = rng.spawn(1)[0]  # spawning draws nothing from rng
        self._itd_args, self._itd = None, _NAN
        if self.engine is None:
            self.engine = self._make_engine(rng)
        else:
            self.engine.reseed(rng)

    def last_itd(self) -> float:
        """The ITD (s) of the window heard last, drawn once per window; NaN before the first."""
        if self._itd_args is not None:
            mics_xyz, source_xyz, facing, mean = self._itd_args
            self._itd_args = None
            engine = self.engine
            # acoustics.itd's direct_energies and geometric_itd, on plain floats (the same
            # operations in the same order, so the same numbers, at a tenth of the cost)
            left, right = (tuple(m) for m in np.asarray(mics_xyz, dtype=float).tolist())
            src = tuple(np.asarray(source_xyz, dtype=float).tolist())
            l_sq = (left[0] - src[0]) ** 2 + (left[1] - src[1]) ** 2 + (left[2] - src[2]) ** 2
            r_sq = (right[0] - src[0]) ** 2 + (right[1] - src[1]) ** 2 + (right[2] - src[2]) ** 2
            if isinstance(engine.directivity, Omnidirectional):
                g_l = g_r = 1.0  # what emission_gain gives, without its cost
            else:
                g_l, g_r = emission_gain(engine.directivity, source_xyz, facing, mics_xyz).tolist()
            power = engine.signal_power
            direct = (power * g_l**2 / l_sq + power * g_r**2 / r_sq) / 2
            rest = (float(mean[0]) + float(mean[1])) / 2 - direct
            q = direct / rest if rest > 0 else math.inf
            tau = (math.dist(left, src) - math.dist(right, src)) / SPEED_OF_SOUND
            limit = math.dist(left, right) / SPEED_OF_SOUND
            self._itd = self.itd_fluctuation.sample(tau, q, limit, self._itd_rng)
        return self._itd

    def hear(
        self, t: float, mics_xyz: np.ndarray, source_xyz: np.ndarray, facing: float
    ) -> tuple[float, float]:
        if self.engine is None:
            raise RuntimeError("call reset(rng) before hear()")
        stats = self.engine.statistics(source_xyz, facing, mics_xyz, t)
        e_left, e_right = self.engine.sample(stats)
        self._itd_args = (mics_xyz, source_xyz, facing, stats.mean)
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
        self._sounding = True

    def reset(self, rng: np.random.Generator) -> None:
        a, b = rng.spawn(2)
        self.active.reset(a)
        self.silent.reset(b)

    def hear(
        self, t: float, mics_xyz: np.ndarray, source_xyz: np.ndarray, facing: float
    ) -> tuple[float, float]:
        self._sounding = bool(self.gate(t))
        listener = self.active if self._sounding else self.silent
        return listener.hear(t, mics_xyz, source_xyz, facing)

    def last_itd(self) -> float:
        """The active listener's ITD while the source sounds; NaN through its silences
        (no direct path to time: the ITD of ambient noise says nothing of the source)."""
        return listener_itd(self.active) if self._sounding else _NAN
