"""Build and run a scenario: servo, source, zones, listener, world, teaching, closed loop."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from ..acoustics.directivity import Directivity, make_directivity
from ..acoustics.signals import IntermittentSource, Signal, make_signal
from ..core.estimates import EstimateStrategy, make_estimate
from ..core.feedforward import FeedForward
from ..core.frontback import FrontBackProbe
from ..core.gains import Gain, make_gain
from ..core.geometry import MicPair, Pose
from ..core.law import VelocityLimits
from ..core.paper import SAMPLE_RATE, WINDOW_LENGTH
from ..core.servo import Servo
from ..loop import StepCallback, drive
from ..simulation.driver import teach_pose, teach_servo
from ..simulation.listeners import FreeFieldListener, Listener
from ..simulation.results import RunResult
from ..simulation.robot import Unicycle
from ..simulation.trajectories import Trajectory, make_trajectory
from ..simulation.world import SimulatedWorld
from .schema import STATIONARY_SIGNALS, Scenario, ScenarioError

__all__ = [
    "SourceSpec",
    "ScenarioBuild",
    "build_servo",
    "build_source",
    "build_listener",
    "build_world",
    "run_scenario",
]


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
        ild=s["ild"],
        gain_norm=s["gain_norm"],
        saturation=s["saturation"],
        feedforward=_feedforward(scenario),
        activity=_activity(scenario),
        frontback=_frontback(scenario),
    )


def _frontback(scenario: Scenario) -> FrontBackProbe | None:
    fb = scenario["servo"]["frontback"]
    if not fb["enabled"]:
        return None
    try:
        return FrontBackProbe(period=scenario["dt"], rate=fb["rate"], duration=fb["duration"],
                              turn=fb["turn"], reprobe=fb["reprobe"],
                              fall_db=fb["fall_db"])  # fmt: skip
    except ValueError as exc:
        raise ScenarioError(f"servo.frontback: {exc}") from None


def _activity(scenario: Scenario):
    act = scenario["servo"]["activity"]
    if not act["enabled"]:
        return None
    from ..sensing.activity import ActivityDetector

    return ActivityDetector(period=scenario["dt"], on_db=act["on_db"], off_db=act["off_db"],
                            hangover=act["hangover"], attack=act["attack"], tau=act["tau"],
                            drop_db=act["drop_db"], subtract=act["subtract"],
                            start_silent=act["start_silent"], silence=act["silence"],
                            max_silence=act["max_silence"],
                            predict_tau=act["predict_tau"], average=act["average"],
                            floor=act["floor"], span=act["span"], smoothing=act["smoothing"],
                            bias=act["bias"], gated=act["gated"], aging=act["aging"])  # fmt: skip


def _feedforward(scenario: Scenario) -> FeedForward | None:
    ff = scenario["servo"]["feedforward"]
    if not ff["enabled"]:
        return None
    return FeedForward(period=scenario["dt"], alpha=ff["alpha"], beta=ff["beta"],
                       max_rate=ff["max_rate"], coast=ff["coast"])  # fmt: skip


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
#: Teaching from a source with pauses hears at most this many times teach.windows windows.
TEACH_TRIES = 20
#: The robot and its microphones must stay this far from every wall, in metres.
WALL_MARGIN = 0.1


#: Signals that the run's signal engine starts at t = 0 rather than in steady state: a
#: recording and bursts (their arrays begin and end as they will, not as a loop).
UNLOOPED_SIGNALS = ("wav", "intermittent")


def source_kind(scenario: Scenario) -> str:
    return str(scenario["source"]["signal"].get("kind"))


def build_environment(scenario: Scenario, noise_powers: list[float] | None = None):
    """The scenario's zones as an :class:`~.acoustics.rooms.Environment`, or None in free
    field. With ``noise_powers``, each zone carries its ambient noise as ``noise_db``.
    Named materials are averaged over the octave bands weighted by the source's band
    shares in the broadband mode (:func:`_material_band_weights`)."""
    from ..acoustics.rooms import Environment, ShoeboxRoom

    zones = scenario["environment"]["zones"]
    if not zones:
        return None
    weights = _material_band_weights(scenario)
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
                    air_absorption=bool(scenario["environment"]["air_absorption"]),
                    band_weights=weights if "materials" in acoustic else None,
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


def _material_band_weights(scenario: Scenario | dict[str, Any]) -> tuple[float, ...] | None:
    """The source's octave-band shares (:func:`.acoustics.bands.signal_band_powers`) when
    a zone has named materials and the mode is broadband, else None."""
    env = scenario["environment"]
    if env["bands"] != "broadband":
        return None
    named = False
    for zone in env["zones"]:
        mats = zone["materials"] if zone["rt60"] <= 0 else None
        values = mats.values() if isinstance(mats, Mapping) else [mats]
        named = named or any(isinstance(v, str) and v != "" for v in values)
    if not named:
        return None
    from ..acoustics.bands import signal_band_powers

    return tuple(float(v) for v in signal_band_powers(build_source(scenario).signal, FS))


ExpectedFn = Callable[[np.ndarray, np.ndarray, float], np.ndarray]


class ScenarioBuild:
    """Everything a scenario's run needs, each part built once: the source, the zones
    (one :class:`~.acoustics.rooms.Environment`, noise-free; the ambient noise of each zone
    goes to the engines), the noise-free reference energies, the noise floors, the
    workspace, the listeners, the servo and the world.

    Construction checks the scenario against its geometry (start pose, source path,
    teaching pose), so a run that cannot start fails before anything is built.
    """

    def __init__(self, scenario: Scenario, source: SourceSpec | None = None) -> None:
        self.scenario = scenario
        self.mics = mics_of(scenario)
        self.source = source if source is not None else build_source(scenario)
        self.environment = build_environment(scenario)
        self.inside = self._workspace()

    # -- geometry checks ----------------------------------------------------------------
    def check(self) -> None:
        """Raise :class:`ScenarioError` if the run cannot start: the robot in a wall, the
        source leaving the zones, or a teaching pose outside them."""
        start = Pose(*self.scenario["robot"]["start"])
        if self.inside is not None and not self.inside(start.as_array()):
            raise ScenarioError(
                "robot.start: the robot and its microphones must stand inside the zones, "
                f"at least {WALL_MARGIN} m from the walls; got {start.as_array().tolist()}"
            )
        self._check_source_path()
        _ = self.spectrum  # environment.bands = "octave" needs the energy engine
        if self.environment is not None:
            mics_xyz, _, _ = self.teach_geometry()
            zones = self.environment.zones
            if not all(any(z.contains(m) for z in zones) for m in mics_xyz):
                raise ScenarioError(
                    "teach.distance: the teaching pose, this far in front of the source along "
                    "its heading at t = 0, puts the microphones outside the zones; move the "
                    "source or turn it"
                )

    def _check_source_path(self) -> None:
        """The source must stay inside the zones for the whole run, at every step."""
        env = self.environment
        if env is None:
            return
        sc = self.scenario
        n = int(round(sc["duration"] / sc["dt"]))
        t = np.arange(n + 1) * sc["dt"]
        xy = np.asarray(self.source.trajectory.position(t), dtype=float).reshape(-1, 2)
        lo = np.array([z.origin for z in env.zones])
        hi = lo + np.array([z.size[:2] for z in env.zones])
        held = ((xy[:, None, :] >= lo) & (xy[:, None, :] <= hi)).all(axis=2).any(axis=1)
        if not held.all():
            k = int(np.argmin(held))
            raise ScenarioError(
                f"source.trajectory: the source is outside every zone at t = {t[k]:.2f} s, "
                f"at ({xy[k, 0]:.2f}, {xy[k, 1]:.2f})"
            )

    def _workspace(self) -> Callable[[np.ndarray], bool] | None:
        env = self.environment
        if env is None:
            return None
        return _inside_zones(env, self.mics, WALL_MARGIN)

    def teach_geometry(self) -> tuple[np.ndarray, np.ndarray, float]:
        """Microphone positions at the teaching pose, the source position and its facing."""
        trajectory = self.source.trajectory
        src_xy = np.asarray(trajectory.position(0.0), dtype=float)
        facing = float(trajectory.heading(0.0))
        pose = teach_pose(src_xy, facing, self.scenario["teach"]["distance"], self.mics)
        mics_xyz = Unicycle(self.mics).microphones_xyz(pose.as_array())
        return mics_xyz, np.array([src_xy[0], src_xy[1], self.source.height]), facing

    # -- levels -------------------------------------------------------------------------
    @cached_property
    def signal_power(self) -> float:
        return _signal_power(self.source.signal)

    @cached_property
    def spectrum(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The source's measured spectrum for the energy engine's octave-band mode
        (``environment.bands = "octave"``; the signal engine's band mode filters the signal
        itself, its expected energies come from the energy engine's), else None."""
        sc = self.scenario
        if sc["environment"]["bands"] != "octave":
            return None
        if sc["engine"] not in ("energy", "signal"):
            raise ScenarioError(
                f"environment.bands: 'octave' is simulated by the energy and signal engines, "
                f"got engine {sc['engine']!r}"
            )
        from ..acoustics.bands import signal_spectrum

        return signal_spectrum(self.source.signal, FS)

    @cached_property
    def expected(self) -> ExpectedFn:
        """Noise-free expected energies per microphone (free field, or the energy model)."""
        power = self.signal_power
        if self.scenario["engine"] == "freefield":
            return FreeFieldListener(power=power, directivity=self.source.directivity).expected
        from ..acoustics.energy_engine import EnergyEngine

        ac = self.scenario["acoustics"]
        engine = EnergyEngine(self.environment, signal_power=power, fs=FS, window=WINDOW,
                              directivity=self.source.directivity, max_order=ac["max_order"],
                              mic_spacing=self.mics.spacing, tail=ac["tail"], rng=0,
                              spectrum=self.spectrum)  # fmt: skip
        return lambda mics_xyz, source_xyz, facing: np.asarray(
            engine.mean_energies(source_xyz, facing, mics_xyz), dtype=float
        )

    @cached_property
    def reference_power(self) -> float:
        """Expected signal power (mean of the two mics) at the desired pose: the SNR reference."""
        return float(np.mean(self.expected(*self.teach_geometry())))

    @cached_property
    def noise_powers(self) -> list[float]:
        """Fixed ambient noise floor of each zone (one value in free field), from the SNR at
        the desired pose; a zone's own ``snr_db`` overrides ``acoustics.snr_db``."""
        reference = self.reference_power
        default = self.scenario["acoustics"]["snr_db"]

        def floor(snr: float) -> float:
            return 0.0 if math.isinf(snr) else reference / 10 ** (snr / 10)

        zones = self.scenario["environment"]["zones"]
        if not zones:
            return [floor(default)]
        return [floor(default if math.isinf(z["snr_db"]) else z["snr_db"]) for z in zones]

    # -- parts of the run ---------------------------------------------------------------
    def servo(self) -> Servo:
        return build_servo(self.scenario)

    def listener(
        self,
        noise: list[float] | None = None,
        duration: float | None = None,
        silent: bool = False,
        gated: bool = False,
        teaching: bool = False,
    ) -> Listener:
        """The scenario's acoustic engine behind the :class:`Listener` protocol.

        ``noise`` holds the ambient noise power of each zone (default: :attr:`noise_powers`);
        ``duration`` bounds the source signal that the signal-level engine synthesises.
        ``silent``: the scene with the source silent (the ambient noise alone); ``gated``:
        the source sounds as ``source.gate`` says (the run's listener); ``teaching``: an
        intermittent source is heard sounding (its carrier at its power), since E* is
        taught from the source, not from its silences.
        """
        sc = self.scenario
        gate = sc["source"]["gate"]
        gating = gated and gates_source(gate)
        spectrum = self.spectrum  # raises for a band mode the engine does not simulate
        if gating and sc["engine"] != "signal":
            from ..simulation.listeners import GatedListener, source_gate

            return GatedListener(self.listener(noise, duration),
                                 self.listener(noise, duration, silent=True),
                                 source_gate(gate["onset"], gate["on"], gate["off"]))  # fmt: skip
        engine = sc["engine"]
        ac = sc["acoustics"]
        power = self.signal_power * (1e-300 if silent and engine == "freefield" else 1.0)
        if silent and engine == "energy":
            power = 0.0
        noise = noise if noise is not None else self.noise_powers
        source = self.source
        if engine == "freefield":
            dof = ac["fluctuation_dof"]
            return FreeFieldListener(power=power, directivity=source.directivity,
                                     dof=dof if dof > 0 else None,
                                     noise_power=max(noise))  # fmt: skip
        env = self.environment
        self_noise_db = ac["self_noise_db"]
        self_noise = 0.0 if self_noise_db <= -150 else (
            self.reference_power * 10 ** (self_noise_db / 10)
        )  # fmt: skip
        common: dict[str, Any] = {
            "directivity": source.directivity,
            "max_order": ac["max_order"],
            "self_noise_power": self_noise,
            "gain_mismatch_db": ac["gain_mismatch_db"],
            "tail": ac["tail"],
            "zone_noise_power": [max(n, 0.0) for n in noise],
        }
        spacing = self.mics.spacing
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
                    period=sc["dt"],
                    rng=rng,
                    spectrum=spectrum,
                    **common,
                )  # fmt: skip
            )
        from ..acoustics.signal_engine import SignalEngine
        from ..sensing.energies import StreamingEnergyEstimator
        from ..sensing.preemphasis import SensingBand
        from ..simulation.listeners import SignalListener

        total = (duration if duration is not None else sc["duration"]) + 1.0
        if source_kind(sc) in STATIONARY_SIGNALS:
            total = min(total, LOOP_SECONDS)  # the engine loops it; memory stays bounded
        elif total > MAX_SIGNAL_SECONDS:
            raise ScenarioError(
                f"duration: the signal engine synthesises a {source_kind(sc)!r} signal for the "
                f"whole run; keep it under {MAX_SIGNAL_SECONDS:.0f} s"
            )

        if gating and source_kind(sc) in STATIONARY_SIGNALS:
            total = (duration if duration is not None else sc["duration"]) + 1.0
        mask = None
        if gating or silent:
            n = int(round(total * FS))
            mask = np.zeros(n) if silent else gate_mask(gate, n)

        # A source heard at teaching, or a steady one, has been sounding for ever: the signal
        # is looped, so the first window is already in reverberant steady state. In the run,
        # a gated source, a recording or bursts begin at t = 0 in a quiet room: silent
        # before (a looped array would fill the room with the sound of its own end).
        loop = teaching or (mask is None and source_kind(sc) not in UNLOOPED_SIGNALS)
        sound = source.signal
        if teaching and isinstance(sound, IntermittentSource):
            sound = _at_power(sound.carrier, sound.power)

        def make(rng: np.random.Generator) -> SignalEngine:
            signal_rng, engine_rng = rng.spawn(2)
            signal = sound.generate(total, FS, signal_rng)
            if mask is not None:
                signal = signal * mask[: len(signal)]
            return SignalEngine(env, signal, fs=FS, mic_spacing=spacing, rng=engine_rng,
                                bands=sc["environment"]["bands"], loop=loop,
                                **common)  # fmt: skip

        sensing = sc["sensing"]
        band = SensingBand(sensing["preemphasis"], sensing["highpass"],
                           sensing["highpass_order"])  # fmt: skip
        return SignalListener(make, int(round(sc["dt"] * FS)),
                              StreamingEnergyEstimator(hop=1, band=band),
                              expected=self.expected)  # fmt: skip

    @cached_property
    def teach_noise_powers(self) -> list[float]:
        """The ambient noise power at teaching, in each zone: ``teach.snr_db`` when set,
        else the run's own (:attr:`noise_powers`)."""
        snr = self.scenario["teach"]["snr_db"]
        if math.isinf(snr):
            return self.noise_powers
        return [self.reference_power / 10 ** (snr / 10)] * len(self.noise_powers)

    def teach_noise(self, servo: Servo, silent: Listener, rng: np.random.Generator) -> None:
        """Let ``servo`` learn the noise floor at the teaching pose, the source silent."""
        mics_xyz, src, facing = self.teach_geometry()
        silent.reset(rng)
        for _ in range(self.scenario["teach"]["windows"]):
            left, right = silent.hear(0.0, mics_xyz, src, facing)
            servo.learn_noise(float(left), float(right))

    def teach(self, servo: Servo, listener: Listener, rng: np.random.Generator) -> None:
        """Teach ``servo`` its desired features as the scenario says.

        A servo with an activity detector, taught from a non-stationary source (a WAV
        of speech, with its pauses), averages the windows that rise ``on_db`` above the
        noise floor learned at the teaching place, so that E* is the source's, not its
        silences'.
        """
        teach = self.scenario["teach"]
        # Any controller can be taught (the localize-then-move baseline has no detector).
        config = getattr(servo, "config", None)
        act = getattr(config, "activity", None)
        floor = getattr(servo, "noise_floor", None)
        if act is not None and floor is not None and source_kind(self.scenario) not in (
            *STATIONARY_SIGNALS, "intermittent"
        ):  # fmt: skip
            self._teach_when_heard(servo, listener, rng, act.on_db, floor)
            return
        teach_servo(
            servo,
            listener,
            self.source.trajectory,
            teach["distance"],
            source_height=self.source.height,
            windows=teach["windows"],
            rho=None if teach["rho"] == 0 else teach["rho"],
            rng=rng,
        )

    def _teach_when_heard(self, servo: Servo, listener: Listener, rng: np.random.Generator,
                          on_db: float, floor: tuple[float, float]) -> None:  # fmt: skip
        teach = self.scenario["teach"]
        mics_xyz, src, facing = self.teach_geometry()
        listener.reset(rng)
        threshold = 0.5 * (floor[0] + floor[1]) * 10 ** (on_db / 10)
        heard = []
        for _ in range(TEACH_TRIES * teach["windows"]):
            left, right = listener.hear(0.0, mics_xyz, src, facing)
            if 0.5 * (left + right) > threshold:
                heard.append((left, right))
                if len(heard) == teach["windows"]:
                    break
        if not heard:
            raise ScenarioError("teach: the source was never heard above the noise floor "
                                "at the teaching pose")  # fmt: skip
        act = servo.config.activity
        if getattr(act, "average", 0.0) > 0.0:
            self._teach_averaged(servo, listener, rng, floor)
            return
        # A window that straddles a pause holds part silence: keep those near the median.
        heard_arr = np.array(heard)
        level = heard_arr.mean(axis=1)
        near = level >= np.median(level) * 10 ** (-servo.config.activity.drop_db / 10)
        left, right = heard_arr[near].mean(axis=0)
        servo.teach(left=float(left), right=float(right),
                    rho=None if teach["rho"] == 0 else teach["rho"])  # fmt: skip

    def _teach_averaged(self, servo: Servo, listener: Listener, rng: np.random.Generator,
                        floor: tuple[float, float]) -> None:  # fmt: skip
        """E* and rho* as the run will read them with ``activity.average``: the windows
        the detector hears, box-averaged as the servo averages them (a syllabic
        modulation cancels; a pause's tail is left out), then averaged."""
        teach = self.scenario["teach"]
        act = servo.config.activity
        mics_xyz, src, facing = self.teach_geometry()
        listener.reset(rng)
        state = act.start()
        state.floor.left, state.floor.right = floor
        span = max(1, int(round(act.average / act.period)))
        means = []
        for _ in range(TEACH_TRIES * teach["windows"]):
            left, right = listener.hear(0.0, mics_xyz, src, facing)
            if state.update(act, float(left), float(right)) and len(state.recent) >= span:
                means.append(state.mean_recent())
                if len(means) == teach["windows"] * span:
                    break
        if not means:
            raise ScenarioError("teach: the source was never heard above the noise floor "
                                "at the teaching pose")  # fmt: skip
        left, right = np.mean(np.array(means), axis=0)
        servo.teach(left=float(left), right=float(right),
                    rho=None if teach["rho"] == 0 else teach["rho"])  # fmt: skip

    def world(self, listener: Listener | None = None) -> SimulatedWorld:
        """The scenario's world, stepped from outside (see :mod:`auralservo.loop`)."""
        sc = self.scenario
        return SimulatedWorld(
            listener if listener is not None else self.listener(),
            self.source.trajectory,
            Pose(*sc["robot"]["start"]),
            self.mics,
            duration=sc["duration"],
            dt=sc["dt"],
            source_height=self.source.height,
            inside=self.inside,
        )

    def metadata(self) -> dict[str, Any]:
        sc = self.scenario
        return {"scenario": sc.name, "engine": sc["engine"], "seed": sc["seed"],
                "noise_power": max(self.noise_powers)}  # fmt: skip

    def run(self, on_step: StepCallback | None = None) -> RunResult:
        """Teach, then drive the servo through the world (see :func:`run_scenario`)."""
        self.check()
        sc = self.scenario
        teach_seed, run_seed = np.random.SeedSequence(sc["seed"]).spawn(2)
        servo = self.servo()
        gate = sc["source"]["gate"]
        teach_noise = self.teach_noise_powers
        separate = sc["engine"] == "signal" or gates_source(gate) or (
            teach_noise != self.noise_powers
        )  # fmt: skip
        if separate:
            teach_duration = TEACH_TRIES * sc["teach"]["windows"] * sc["dt"] + 1.0
            teacher = self.listener(teach_noise, duration=teach_duration, teaching=True)
            listener = self.listener(gated=True)
        else:  # one listener: the energy engine is reseeded, not rebuilt
            teacher = listener = self.listener()
        teach_rng = np.random.default_rng(teach_seed)
        if servo.config.activity is not None:
            self.teach_noise(servo, self.listener(teach_noise, duration=teach_duration
                                                  if separate else None, silent=True),
                             teach_rng)  # fmt: skip
        # The run starts from the teaching place's noise floor and learns its own in the
        # silences it hears.
        self.teach(servo, teacher, teach_rng)
        return drive(
            servo,
            self.world(listener),
            seed=np.random.default_rng(run_seed),
            on_step=on_step,
            desired_distance=sc["teach"]["distance"] if servo.task.uses_energy else None,
            metadata=self.metadata(),
        )


@dataclass(frozen=True)
class _at_power:
    """A signal scaled to mean square ``power`` (an intermittent source's carrier)."""

    signal: Signal
    power: float

    def generate(self, duration: float, fs: int, rng: np.random.Generator) -> np.ndarray:
        x = self.signal.generate(duration, fs, rng)
        ms = float(np.mean(x**2))
        return x * math.sqrt(self.power / ms) if ms > 0 else x


def gates_source(gate: dict[str, float]) -> bool:
    """Whether ``source.gate`` ever silences the source (an onset, or off periods)."""
    return gate["onset"] > 0 or gate["off"] > 0


def gate_mask(gate: dict[str, float], n: int) -> np.ndarray:
    """The source's on/off gain for ``n`` samples at FS (``source.gate``, as
    :func:`~auralservo.simulation.listeners.source_gate` says for one instant)."""
    t = np.arange(n) / FS
    on = t >= gate["onset"]
    if gate["on"] > 0 and gate["off"] > 0:
        on &= np.mod(t - gate["onset"], gate["on"] + gate["off"]) < gate["on"]
    return on.astype(float)


def _inside_zones(env: Any, mics: MicPair, margin: float) -> Callable[[np.ndarray], bool]:
    """``inside(pose)``: the wheel axis and both microphones at least ``margin`` inside the
    union of the zones. A point is clear when a ring of radius ``margin`` around it lies in
    the union, so zones that touch (a door between a room and a corridor) connect."""
    robot = Unicycle(mics)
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
        m = robot.microphones_xyz(pose)
        return (
            clear_of_walls(float(pose[0]), float(pose[1]))
            and clear_of_walls(float(m[0, 0]), float(m[0, 1]))
            and clear_of_walls(float(m[1, 0]), float(m[1, 1]))
        )

    return inside


# -- the functions of earlier releases, each a view of one ScenarioBuild ------------------
def check_source_path(scenario: Scenario, source: SourceSpec) -> None:
    """The source must stay inside the zones for the whole run (sampled every step)."""
    ScenarioBuild(scenario, source)._check_source_path()


def _teach_geometry(scenario: Scenario, source: SourceSpec):
    return ScenarioBuild(scenario, source).teach_geometry()


def reference_power(scenario: Scenario, source: SourceSpec) -> float:
    """Expected signal power (mean of the two mics) at the desired pose: the SNR reference."""
    return ScenarioBuild(scenario, source).reference_power


def noise_powers(scenario: Scenario, source: SourceSpec) -> list[float]:
    """Fixed ambient noise floor of each zone (one value in free field)."""
    return ScenarioBuild(scenario, source).noise_powers


def build_listener(
    scenario: Scenario,
    source: SourceSpec,
    noise: list[float] | None = None,
    duration: float | None = None,
) -> Listener:
    """The scenario's acoustic engine behind the :class:`Listener` protocol."""
    return ScenarioBuild(scenario, source).listener(noise, duration)


def workspace(
    scenario: Scenario, margin: float = WALL_MARGIN
) -> Callable[[np.ndarray], bool] | None:
    """True while the robot's wheel axis and both microphones are inside the zones, at least
    ``margin`` from any wall; None in free field (no walls)."""
    env = build_environment(scenario)
    return None if env is None else _inside_zones(env, mics_of(scenario), margin)


def build_world(scenario: Scenario) -> SimulatedWorld:
    """The scenario's world with its listener, ready to be reset and stepped. The servo is
    taught separately (:meth:`ScenarioBuild.teach`)."""
    build = ScenarioBuild(scenario)
    build.check()
    return build.world()


def run_scenario(scenario: Scenario, on_step: StepCallback | None = None) -> RunResult:
    """Teach the desired features as the scenario says, then run the closed loop.

    Random streams (SPEC 7): one seed, spawned into teaching and the run, so the same seed
    gives the same run. ``on_step(observation, step)`` sees each step as it completes.
    """
    return ScenarioBuild(scenario).run(on_step)
