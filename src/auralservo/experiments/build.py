"""Build and run a scenario: servo, source, listener, teaching, closed loop."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..acoustics.directivity import Directivity, make_directivity
from ..acoustics.signals import Signal, make_signal
from ..core.estimates import EstimateStrategy, make_estimate
from ..core.gains import Gain, make_gain
from ..core.geometry import MicPair, Pose
from ..core.law import VelocityLimits
from ..core.paper import SAMPLE_RATE, WINDOW_LENGTH
from ..core.servo import Servo
from ..simulation.driver import simulate, teach_pose, teach_servo
from ..simulation.listeners import FreeFieldListener, Listener
from ..simulation.results import RunResult
from ..simulation.robot import Unicycle
from ..simulation.trajectories import Trajectory, make_trajectory
from .schema import STATIONARY_SIGNALS, Scenario, ScenarioError

__all__ = ["SourceSpec", "build_servo", "build_source", "build_listener", "run_scenario"]


def _factory(path: str, factory: Callable[..., Any], table: dict[str, Any]) -> Any:
    params = dict(table)
    kind = params.pop("kind")
    try:
        return factory(kind, **params)
    except (TypeError, ValueError, OSError) as exc:  # OSError: a WAV file that is missing
        raise ScenarioError(f"{path}: {exc}") from None


def _gain(table: dict[str, Any]) -> Gain:
    return _factory("servo.gain", make_gain, table)


def _estimate(table: dict[str, Any]) -> EstimateStrategy:
    return _factory("servo.estimate", make_estimate, table)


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
    """The signal's mean square: its ``power``, or measured when it has none (a WAV file
    kept at its own level)."""
    power = getattr(signal, "power", None)
    if power is not None:
        return float(power)
    return float(np.mean(signal.generate(10.0, FS, np.random.default_rng(0)) ** 2))


#: Sampling rate and energy window of the acoustic engines (the paper's Sec. VI-A).
FS = SAMPLE_RATE
WINDOW = WINDOW_LENGTH
#: A stationary source signal is synthesised this long at most, and looped.
LOOP_SECONDS = 60.0
#: A non-stationary one is synthesised for the whole run, up to this long.
MAX_SIGNAL_SECONDS = 900.0


def source_kind(scenario: Scenario) -> str:
    return str(scenario["source"]["signal"].get("kind"))


def check_source_path(scenario: Scenario, source: SourceSpec) -> None:
    """The source must stay inside the zones for the whole run (sampled every step)."""
    env = build_environment(scenario)
    if env is None:
        return
    t = np.arange(0.0, scenario["duration"], scenario["dt"])
    xy = np.asarray(source.trajectory.position(t), dtype=float).reshape(-1, 2)
    lo = np.array([z.origin for z in env.zones])
    hi = lo + np.array([z.size[:2] for z in env.zones])
    held = ((xy[:, None, :] >= lo) & (xy[:, None, :] <= hi)).all(axis=2).any(axis=1)
    if not held.all():
        k = int(np.argmin(held))
        raise ScenarioError(
            f"source.trajectory: the source is outside every zone at t = {t[k]:.2f} s, "
            f"at ({xy[k, 0]:.2f}, {xy[k, 1]:.2f})"
        )


def build_environment(scenario: Scenario, noise_powers: list[float] | None = None):
    """The scenario's zones as an :class:`~.acoustics.rooms.Environment`, or None."""
    from ..acoustics.rooms import Environment, ShoeboxRoom

    zones = scenario["environment"]["zones"]
    if not zones:
        return None
    rooms = []
    for i, zone in enumerate(zones):
        noise = None if noise_powers is None or noise_powers[i] <= 0 else noise_powers[i]
        if zone["rt60"] > 0:
            acoustic: dict[str, Any] = {"rt60": zone["rt60"]}
        else:
            acoustic = {"materials": zone["materials"] if zone["materials"] != "" else 1.0}
        try:
            rooms.append(
                ShoeboxRoom(
                    size=tuple(zone["size"]),
                    origin=tuple(zone["origin"]),
                    noise_db=None if noise is None else 10.0 * math.log10(noise),
                    name=zone["name"],
                    **acoustic,
                )
            )
        except ValueError as exc:
            raise ScenarioError(f"environment.zones[{i}]: {exc}") from None
    table = scenario["environment"]
    try:
        return Environment(rooms, crossfade=table["crossfade"], blend=table["blend"])
    except ValueError as exc:
        raise ScenarioError(f"environment: {exc}") from None


ExpectedFn = Callable[[np.ndarray, np.ndarray, float], np.ndarray]


def _expected_fn(scenario: Scenario, source: SourceSpec) -> ExpectedFn:
    """Noise-free expected energies per microphone (free field, or the energy-domain model)."""
    power = _signal_power(source.signal)
    if scenario["engine"] == "freefield":
        return FreeFieldListener(power=power, directivity=source.directivity).expected
    from ..acoustics.energy_engine import EnergyEngine

    ac = scenario["acoustics"]
    engine = EnergyEngine(build_environment(scenario), signal_power=power, fs=FS, window=WINDOW,
                          directivity=source.directivity, max_order=ac["max_order"],
                          mic_spacing=mics_of(scenario).spacing, tail=ac["tail"],
                          rng=0)  # fmt: skip
    return lambda mics_xyz, source_xyz, facing: np.asarray(
        engine.mean_energies(source_xyz, facing, mics_xyz), dtype=float
    )


def _teach_geometry(scenario: Scenario, source: SourceSpec):
    src_xy = np.asarray(source.trajectory.position(0.0), dtype=float)
    facing = float(source.trajectory.heading(0.0))
    mics = mics_of(scenario)
    pose = teach_pose(src_xy, facing, scenario["teach"]["distance"], mics)
    mics_xyz = Unicycle(mics).microphones_xyz(pose.as_array())
    return mics_xyz, np.array([src_xy[0], src_xy[1], source.height]), facing


def reference_power(scenario: Scenario, source: SourceSpec) -> float:
    """Expected signal power (mean of the two mics) at the desired pose: the SNR reference."""
    return float(np.mean(_expected_fn(scenario, source)(*_teach_geometry(scenario, source))))


def noise_powers(scenario: Scenario, source: SourceSpec) -> list[float]:
    """Fixed ambient noise floor of each zone (one value in free field), from the SNR at the
    desired pose; a zone's own ``snr_db`` overrides the scenario's ``acoustics.snr_db``."""
    reference = reference_power(scenario, source)
    default = scenario["acoustics"]["snr_db"]

    def floor(snr: float) -> float:
        return 0.0 if math.isinf(snr) else reference / 10 ** (snr / 10)

    zones = scenario["environment"]["zones"]
    if not zones:
        return [floor(default)]
    return [floor(default if math.isinf(z["snr_db"]) else z["snr_db"]) for z in zones]


def build_listener(
    scenario: Scenario,
    source: SourceSpec,
    noise: list[float] | None = None,
    duration: float | None = None,
) -> Listener:
    """The scenario's acoustic engine behind the :class:`Listener` protocol.

    ``noise`` holds the ambient noise power of each zone (see :func:`noise_powers`);
    ``duration`` bounds the source signal that the signal-level engine synthesises.
    """
    engine = scenario["engine"]
    ac = scenario["acoustics"]
    power = _signal_power(source.signal)
    noise = noise if noise is not None else noise_powers(scenario, source)
    if engine == "freefield":
        dof = ac["fluctuation_dof"]
        return FreeFieldListener(power=power, directivity=source.directivity,
                                 dof=dof if dof > 0 else None, noise_power=max(noise))  # fmt: skip
    env = build_environment(scenario, noise)
    self_noise_db = ac["self_noise_db"]
    self_noise = 0.0 if self_noise_db <= -150 else (
        reference_power(scenario, source) * 10 ** (self_noise_db / 10)
    )  # fmt: skip
    common: dict[str, Any] = {
        "directivity": source.directivity,
        "max_order": ac["max_order"],
        "self_noise_power": self_noise,
        "gain_mismatch_db": ac["gain_mismatch_db"],
        "tail": ac["tail"],
    }
    spacing = mics_of(scenario).spacing
    if engine == "energy":
        from ..acoustics.energy_engine import EnergyEngine
        from ..simulation.listeners import EnergyListener

        return EnergyListener(
            lambda rng: EnergyEngine(
                env,
                signal_power=power,
                fs=FS,
                window=WINDOW,
                mic_spacing=spacing,
                period=scenario["dt"],
                rng=rng,
                **common,
            )  # fmt: skip
        )
    from ..acoustics.signal_engine import SignalEngine
    from ..simulation.listeners import SignalListener

    total = (duration if duration is not None else scenario["duration"]) + 1.0
    if source_kind(scenario) in STATIONARY_SIGNALS:
        total = min(total, LOOP_SECONDS)  # the engine loops it; memory stays bounded
    elif total > MAX_SIGNAL_SECONDS:
        raise ScenarioError(
            f"duration: the signal engine synthesises a {source_kind(scenario)!r} signal for the "
            f"whole run; keep it under {MAX_SIGNAL_SECONDS:.0f} s"
        )

    def make(rng: np.random.Generator) -> SignalEngine:
        signal_rng, engine_rng = rng.spawn(2)
        signal = source.signal.generate(total, FS, signal_rng)
        return SignalEngine(env, signal, fs=FS, mic_spacing=spacing, rng=engine_rng, **common)

    return SignalListener(make, int(round(scenario["dt"] * FS)),
                          expected=_expected_fn(scenario, source))  # fmt: skip


def workspace(scenario: Scenario, margin: float = 0.1) -> Callable[[np.ndarray], bool] | None:
    """True while the robot's wheel axis and both microphones are inside the zones, at least
    ``margin`` from any wall; None in free field (no walls).

    A point is clear when a ring of radius ``margin`` around it lies in the union of the
    zones, so zones that touch (a door between a room and a corridor) connect.
    """
    env = build_environment(scenario)
    if env is None:
        return None
    robot = Unicycle(mics_of(scenario))
    lo = np.array([z.origin for z in env.zones])  # (Z, 2)
    hi = lo + np.array([z.size[:2] for z in env.zones])
    angles = np.linspace(0.0, 2.0 * math.pi, 8, endpoint=False)
    ring = np.vstack([[0.0, 0.0], margin * np.column_stack([np.cos(angles), np.sin(angles)])])

    boxes = [(a[0] + margin, a[1] + margin, b[0] - margin, b[1] - margin)
             for a, b in zip(lo.tolist(), hi.tolist())]  # fmt: skip

    def clear_of_walls(x: float, y: float) -> bool:
        if any(x0 <= x <= x1 and y0 <= y <= y1 for x0, y0, x1, y1 in boxes):
            return True  # well inside one zone: the common case, on plain floats
        probes = (np.array([x, y]) + ring)[:, None, :]  # near a wall or in a doorway
        return bool(((probes >= lo) & (probes <= hi)).all(axis=2).any(axis=1).all())

    def inside(pose: np.ndarray) -> bool:
        mics = robot.microphones_xyz(pose)
        return (
            clear_of_walls(float(pose[0]), float(pose[1]))
            and clear_of_walls(float(mics[0, 0]), float(mics[0, 1]))
            and clear_of_walls(float(mics[1, 0]), float(mics[1, 1]))
        )

    return inside


def run_scenario(scenario: Scenario, on_step: Callable[..., None] | None = None) -> RunResult:
    """Teach the desired features as the scenario says, then run the closed loop.

    Random streams (SPEC 7): one seed, spawned into teaching acoustics, teaching draws,
    and the run, so the same seed gives the same run.
    """
    teach_seed, run_seed = np.random.SeedSequence(scenario["seed"]).spawn(2)
    inside = workspace(scenario)
    start = Pose(*scenario["robot"]["start"])
    if inside is not None and not inside(start.as_array()):
        raise ScenarioError(
            "robot.start: the robot and its microphones must stand inside the zones, "
            f"at least 0.1 m from the walls; got {start.as_array().tolist()}"
        )
    source = build_source(scenario)
    check_source_path(scenario, source)
    if inside is not None:
        mics_xyz, _, _ = _teach_geometry(scenario, source)
        zones = build_environment(scenario).zones
        if not all(any(z.contains(m) for z in zones) for m in mics_xyz):
            raise ScenarioError(
                "teach.distance: the teaching pose, this far in front of the source along its "
                "heading at t = 0, puts the microphones outside the zones; move the source or "
                "turn it"
            )
    noise = noise_powers(scenario, source)
    servo = build_servo(scenario)
    teach = scenario["teach"]
    teach_duration = teach["windows"] * scenario["dt"] + 1.0
    teach_servo(
        servo,
        build_listener(scenario, source, noise, duration=teach_duration),
        source.trajectory,
        teach["distance"],
        source_height=source.height,
        windows=teach["windows"],
        rho=None if teach["rho"] == 0 else teach["rho"],
        rng=np.random.default_rng(teach_seed),
    )
    return simulate(
        servo,
        build_listener(scenario, source, noise),
        source.trajectory,
        start,
        duration=scenario["duration"],
        dt=scenario["dt"],
        source_height=source.height,
        desired_distance=teach["distance"] if servo.task.uses_energy else None,
        rng=np.random.default_rng(run_seed),
        on_step=on_step,
        inside=inside,
        metadata={
            "scenario": scenario.name,
            "engine": scenario["engine"],
            "seed": scenario["seed"],
            "noise_power": max(noise),
        },  # fmt: skip
    )
