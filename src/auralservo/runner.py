"""Build and run a scenario: servo, source, listener, teaching, closed loop."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from .acoustics.directivity import Directivity, make_directivity
from .acoustics.signals import Signal, make_signal
from .estimates import CircleEstimate, EstimateStrategy, FixedEstimate
from .gains import AdaptiveGain, ConstantGain, Gain
from .geometry import MicPair, Pose
from .law import VelocityLimits
from .listeners import FreeFieldListener, Listener
from .results import RunResult
from .robot import Unicycle
from .scenario import Scenario, ScenarioError
from .servo import Servo
from .simulation import simulate, teach_pose, teach_servo
from .trajectories import Trajectory, make_trajectory

__all__ = ["SourceSpec", "build_servo", "build_source", "build_listener", "run_scenario"]


def _factory(path: str, factory: Callable[..., Any], table: dict[str, Any]) -> Any:
    params = dict(table)
    kind = params.pop("kind")
    try:
        return factory(kind, **params)
    except (TypeError, ValueError) as exc:
        raise ScenarioError(f"{path}: {exc}") from None


def _gain(table: dict[str, Any]) -> Gain:
    kinds = {"adaptive": AdaptiveGain, "constant": ConstantGain}
    return _factory("servo.gain", lambda k, **p: _kinded(kinds, "gain", k, p), table)


def _estimate(table: dict[str, Any]) -> EstimateStrategy:
    kinds = {"fixed": FixedEstimate, "circle": CircleEstimate}
    return _factory("servo.estimate", lambda k, **p: _kinded(kinds, "estimate", k, p), table)


def _kinded(kinds: dict[str, type], what: str, kind: str, params: dict[str, Any]) -> Any:
    if kind not in kinds:
        raise ValueError(f"unknown {what} kind {kind!r}; valid kinds: {', '.join(kinds)}")
    try:
        return kinds[kind](**params)
    except TypeError as exc:
        raise ValueError(f"bad parameters for {what} kind {kind!r}: {exc}") from None


def mics_of(scenario: Scenario) -> MicPair:
    return MicPair(**scenario["robot"]["mics"])


def build_servo(scenario: Scenario) -> Servo:
    """The servo a scenario describes (desired features not yet taught)."""
    s = scenario["servo"]
    return Servo(
        mics_of(scenario),
        task=s["task"],
        gain=_gain(s["gain"]),
        estimate=_estimate(s["estimate"]),
        limits=VelocityLimits(s["linear_limit"], s["angular_limit"]),
        interaction=s["interaction"],
    )


@dataclass(frozen=True)
class SourceSpec:
    signal: Signal
    directivity: Directivity
    trajectory: Trajectory
    height: float


def build_source(scenario: Scenario) -> SourceSpec:
    src = scenario["source"]
    return SourceSpec(
        signal=_factory("source.signal", make_signal, src["signal"]),
        directivity=_factory("source.directivity", make_directivity, src["directivity"]),
        trajectory=_factory("source.trajectory", make_trajectory, src["trajectory"]),
        height=src["height"],
    )


def _signal_power(signal: Signal) -> float:
    power = getattr(signal, "power", None)
    return 1.0 if power is None else float(power)


def build_listener(
    scenario: Scenario, source: SourceSpec, noise_power: float = 0.0, rng: Any = None
) -> Listener:
    """The acoustic engine of the scenario behind the :class:`Listener` protocol."""
    engine = scenario["engine"]
    ac = scenario["acoustics"]
    if engine == "freefield":
        dof = ac["fluctuation_dof"]
        return FreeFieldListener(
            power=_signal_power(source.signal),
            directivity=source.directivity,
            dof=dof if dof > 0 else None,
            noise_power=noise_power,
        )
    raise ScenarioError(f"engine: {engine!r} is not available in this build")


def _noise_power(scenario: Scenario, source: SourceSpec) -> float:
    """Fixed ambient noise floor from the SNR at the desired (teaching) pose."""
    snr = scenario["acoustics"]["snr_db"]
    if math.isinf(snr):
        return 0.0
    clean = build_listener(scenario, source)
    src_xy = np.asarray(source.trajectory.position(0.0), dtype=float)
    facing = float(source.trajectory.heading(0.0))
    mics = mics_of(scenario)
    pose = teach_pose(src_xy, facing, scenario["teach"]["distance"], mics)
    mics_xyz = Unicycle(mics).microphones_xyz(pose.as_array())
    src_xyz = np.array([src_xy[0], src_xy[1], source.height])
    expected = clean.expected(mics_xyz, src_xyz, facing)
    return float(np.mean(expected)) / 10 ** (snr / 10)


def run_scenario(scenario: Scenario, on_step: Callable[..., None] | None = None) -> RunResult:
    """Teach the desired features as the scenario says, then run the closed loop."""
    seeds = np.random.SeedSequence(scenario["seed"]).spawn(3)
    source = build_source(scenario)
    noise = _noise_power(scenario, source)
    servo = build_servo(scenario)
    teach = scenario["teach"]
    teach_servo(
        servo,
        build_listener(scenario, source, noise, np.random.default_rng(seeds[0])),
        source.trajectory,
        teach["distance"],
        source_height=source.height,
        windows=teach["windows"],
        rho=None if teach["rho"] == 0 else teach["rho"],
        rng=np.random.default_rng(seeds[1]),
    )
    start = Pose(*scenario["robot"]["start"])
    listener = build_listener(scenario, source, noise, np.random.default_rng(seeds[0]))
    return simulate(
        servo,
        listener,
        source.trajectory,
        start,
        duration=scenario["duration"],
        dt=scenario["dt"],
        source_height=source.height,
        desired_distance=teach["distance"],
        rng=np.random.default_rng(seeds[2]),
        on_step=on_step,
        metadata={
            "scenario": scenario.name,
            "engine": scenario["engine"],
            "seed": scenario["seed"],
            "noise_power": noise,
        },  # fmt: skip
    )
