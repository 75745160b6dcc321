"""Tasks and the aural servo: features stacked into a task, and the law computed over it.

In the spirit of ViSP's vpServo: a :class:`Task` stacks feature objects (see
:mod:`auralservo.core.features`) and names the robot inputs it drives; a :class:`Servo`
turns each pair of energies into a command by q_dot = -lambda J-hat^+ e (eqs. 6 and 40),
with J-hat = L-hat J_r (eqs. 4 and 41). Nothing in the law is specific to a feature.

The servo's configuration (:class:`ServoConfig`) is immutable. Its desired features are
its only state: they change through :meth:`Servo.set_desired` and :meth:`Servo.teach`,
and they are part of its repr, its equality and its copies.
"""

from __future__ import annotations

import copy
import dataclasses
import enum
import math
from dataclasses import dataclass, field
from typing import Any, NamedTuple

from .checks import positive
from .estimates import EstimateStrategy, FixedEstimate, SourceEstimate
from .features import (
    ILD_FEATURES,
    EnergyFeature,
    Feature,
    ILDFeature,
    ITDFeature,
    LogILDFeature,
    Measurement,
    check_energy,
)
from .feedforward import FeedForward, FeedForwardState
from .frontback import FrontBackProbe, FrontBackState
from .gains import Gain, paper_gain
from .geometry import MicPair
from .interaction import apply_robot_jacobian
from .law import SATURATIONS, Command, VelocityLimits, solve
from .silence import SilencePrediction

__all__ = [
    "Task",
    "TASKS",
    "Servo",
    "ServoConfig",
    "ServoStatus",
    "ServoStep",
    "InteractionAt",
    "GainNorm",
    "VANISHING_GAIN_RATIO",
]

_DOFS = ("u", "omega")

#: A gain below this fraction of its value at zero error counts as vanished: the robot
#: barely moves while the error is large (status ``gain_vanished``, not ``ok``).
VANISHING_GAIN_RATIO = 1e-3


@dataclass(frozen=True)
class Task:
    """A stack of features and the inputs (``"u"``, ``"omega"``) that the law drives.

    With two inputs and two features the law inverts J-hat (eq. 40); with one feature and
    two inputs it takes the minimum-norm pseudo-inverse; with one input it drives that
    input alone (the orientation task of Fig. 3 turns only).
    """

    features: tuple[Feature, ...]
    dofs: tuple[str, ...]
    name: str = ""

    def __post_init__(self) -> None:
        features = tuple(self.features)
        if not features or len(features) > 3:
            raise ValueError(f"a task stacks one to three features, got {len(features)}")
        for f in features:
            if not isinstance(f, Feature):
                raise TypeError(
                    f"task features must follow the Feature protocol (value, error, "
                    f"interaction, degenerate, learn, with_desired), got {f!r}"
                )
        names = [f.name for f in features]
        if len(set(names)) != len(names):
            raise ValueError(f"features repeated: {names}")
        dofs = tuple(self.dofs)
        if not dofs or any(q not in _DOFS for q in dofs) or len(set(dofs)) != len(dofs):
            raise ValueError(f"dofs must be a non-empty subset of {_DOFS}, got {self.dofs}")
        object.__setattr__(self, "features", features)
        object.__setattr__(self, "dofs", dofs)

    @classmethod
    def preset(cls, name: str, ild: str = "ratio") -> Task:
        """A task by name (see :data:`TASKS`), its ILD feature chosen by ``ild``."""
        try:
            task = TASKS[name]
        except (KeyError, TypeError):
            raise ValueError(f"unknown task {name!r}; choose one of {sorted(TASKS)}") from None
        return task.with_ild(ild)

    def with_ild(self, ild: str) -> Task:
        """This task with its ILD feature as the paper's ratio or the log-ILD."""
        if ild not in ILD_FEATURES:
            raise ValueError(f"ild must be one of {', '.join(ILD_FEATURES)}, got {ild!r}")
        kind = ILD_FEATURES[ild]
        swapped = tuple(
            kind(f.desired) if isinstance(f, ILDFeature | LogILDFeature) else f
            for f in self.features
        )
        return dataclasses.replace(self, features=swapped)

    @property
    def names(self) -> tuple[str, ...]:
        """The features' names, in stack order."""
        return tuple(f.name for f in self.features)

    @property
    def uses_energy(self) -> bool:
        """Whether a feature of the task is taught from the energy (it fixes a distance)."""
        return any(f.key == "energy" for f in self.features)


#: Named tasks: ILD-only orientation (rotation only, Fig. 3) and its 1x2 pseudo-inverse
#: variant, energy-only distance (translation only) and its pseudo-inverse variant, and the
#: combined positioning task of eqs. (40)-(41). The ILD is the paper's ratio; choose the
#: log-ILD with ``Task.preset(name, ild="log")`` or ``Servo(..., ild="log")``.
TASKS: dict[str, Task] = {
    "ild": Task((ILDFeature(),), ("omega",), "ild"),
    "ild-pinv": Task((ILDFeature(),), ("u", "omega"), "ild-pinv"),
    "energy": Task((EnergyFeature(),), ("u",), "energy"),
    "energy-pinv": Task((EnergyFeature(),), ("u", "omega"), "energy-pinv"),
    "ild+energy": Task((ILDFeature(), EnergyFeature()), ("u", "omega"), "ild+energy"),
    # The ITD (GCC-PHAT) alone turns the robot; with the energy it replaces the ILD; all
    # three stacked give a 3x2 J-hat, solved by least squares.
    "itd": Task((ITDFeature(),), ("omega",), "itd"),
    "itd+energy": Task((ITDFeature(), EnergyFeature()), ("u", "omega"), "itd+energy"),
    "ild+itd+energy": Task(
        (ILDFeature(), ITDFeature(), EnergyFeature()), ("u", "omega"), "ild+itd+energy"
    ),
}


class InteractionAt(enum.Enum):
    """Where L-hat is evaluated, as in vpServo: current features, desired ones, or their mean."""

    CURRENT = "current"
    DESIRED = "desired"
    MEAN = "mean"


class GainNorm(enum.Enum):
    """What the gain reads: ||e||_inf (the paper, Sec. VI-A) or ||J^+ e||_inf (ViSP)."""

    ERROR = "error"
    VELOCITY = "velocity"


class ServoStatus(enum.Enum):
    OK = "ok"
    SATURATED = "saturated"
    SINGULAR = "singular"  # damped least squares was used (det J-hat near 0)
    GAIN_VANISHED = "gain_vanished"  # lambda < VANISHING_GAIN_RATIO lambda(0): barely moves
    DEGENERATE = "degenerate"  # a feature's interaction row is undefined at the estimate
    NO_SIGNAL = "no_signal"  # both channels silent: stop
    SILENT_CHANNEL = "silent_channel"  # one channel silent: stop
    NUMERICAL = "numerical"  # a non-finite intermediate: stop
    INACTIVE = "inactive"  # the activity detector hears silence: hold still
    PROBING = "probing"  # the front/back probe turns the robot before the law drives


class ServoStep(NamedTuple):
    """Everything one control step computed; ``command`` is what the robot should do."""

    command: Command
    status: ServoStatus
    features: tuple[float, ...] = ()
    error: tuple[float, ...] = ()
    jacobian: tuple[tuple[float, ...], ...] = ()
    determinant: float = 0.0
    gain: float = 0.0
    estimate: SourceEstimate | None = None
    names: tuple[str, ...] = ()

    @property
    def stopped(self) -> bool:
        """True when the servo refused to move (no signal, a silent channel, degeneracy)."""
        return self.status in _STOPS


_STOPS = frozenset(
    {
        ServoStatus.DEGENERATE,
        ServoStatus.NO_SIGNAL,
        ServoStatus.SILENT_CHANNEL,
        ServoStatus.NUMERICAL,
        ServoStatus.INACTIVE,
    }
)
_ZERO = Command(0.0, 0.0)
#: The servo's attributes that hold mutable state beyond the desired features.
_STATE_ATTRS = ("_ff", "_act", "_fb", "_pred")


@dataclass(frozen=True)
class ServoConfig:
    """The servo's immutable configuration; see :class:`Servo` for the meaning of each field.

    ``task`` is the task's template: its features' desired values are those a new servo
    starts with (rho* = 1, E* unknown).
    """

    mics: MicPair
    task: Task
    gain: Gain = field(default_factory=paper_gain)
    estimate: EstimateStrategy = field(default_factory=FixedEstimate)
    limits: VelocityLimits = field(default_factory=VelocityLimits)
    interaction: InteractionAt = InteractionAt.CURRENT
    min_energy: float = 0.0
    ild: str = "ratio"
    gain_norm: GainNorm = GainNorm.ERROR
    saturation: str = "scale"
    feedforward: FeedForward | None = None
    activity: Any = None
    frontback: FrontBackProbe | None = None

    def __post_init__(self) -> None:
        init = object.__setattr__
        if not isinstance(self.mics, MicPair):
            raise TypeError(f"mics must be a MicPair, got {self.mics!r}")
        task = self.task
        if isinstance(task, str):
            task = Task.preset(task, self.ild)
        elif isinstance(task, Task):
            task = task.with_ild(self.ild) if self.ild != "ratio" else task
        else:
            raise TypeError(f"task must be a Task or a preset name, got {task!r}")
        init(self, "task", task)
        init(self, "interaction", _enum(InteractionAt, "interaction", self.interaction))
        init(self, "gain_norm", _enum(GainNorm, "gain_norm", self.gain_norm))
        init(self, "min_energy", check_energy("min_energy", self.min_energy))
        if not callable(self.gain):
            raise TypeError(f"gain must be callable as gain(norm), got {self.gain!r}")
        if not callable(getattr(self.estimate, "estimate", None)):
            raise TypeError(f"estimate must have estimate(rho, spacing), got {self.estimate!r}")
        if not isinstance(self.limits, VelocityLimits):
            raise TypeError(f"limits must be VelocityLimits, got {self.limits!r}")
        if self.saturation not in SATURATIONS:
            raise ValueError(
                f"saturation must be one of {', '.join(SATURATIONS)}, got {self.saturation!r}"
            )
        if self.feedforward is not None and not isinstance(self.feedforward, FeedForward):
            raise TypeError(f"feedforward must be a FeedForward or None, got {self.feedforward!r}")
        if self.frontback is not None and not isinstance(self.frontback, FrontBackProbe):
            raise TypeError(f"frontback must be a FrontBackProbe or None, got {self.frontback!r}")
        act = self.activity
        if act is not None and not (
            callable(getattr(act, "start", None))
            and all(hasattr(act, k) for k in ("hold", "subtract", "keep", "period", "tau"))
        ):
            raise TypeError(
                "activity must be an activity detector (auralservo.sensing.activity."
                f"ActivityDetector) or None, got {act!r}"
            )


def _check_itd(value: Any) -> float:
    """The ITD as a float (NaN allowed: not measured); raises ValueError naming ``itd``."""
    if isinstance(value, bool | str | bytes | complex):
        raise TypeError(f"itd must be a real number of seconds, got {value!r}")
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise TypeError(f"itd must be a real number of seconds, got {value!r}") from None
    if math.isinf(value):
        raise ValueError(f"itd must be finite or NaN (not measured), got {value}")
    return value


def _enum(kind: type[enum.Enum], name: str, value: Any) -> Any:
    try:
        return kind(value)
    except ValueError:
        choices = ", ".join(repr(k.value) for k in kind)  # type: ignore[attr-defined]
        raise ValueError(f"{name} must be one of {choices}, got {value!r}") from None


class Servo:
    """The aural servo: energies in, (u, omega) out, by q_dot = -lambda J-hat^+ e.

    Parameters
    ----------
    mics:
        The microphone pair (spacing d and signed offset D_x).
    task:
        A :class:`Task` or a preset name: ``"ild"``, ``"ild-pinv"``, ``"energy"``,
        ``"energy-pinv"``, ``"ild+energy"``.
    gain:
        lambda(x). Default: the paper's 0.45 exp(-1.5 x).
    estimate:
        How x-hat, y-hat are chosen. Default: the paper's fixed strategy (Fig. 6).
    limits:
        Velocity limits; saturation keeps the command's direction.
    interaction:
        Evaluate L-hat at the current features (the paper), the desired ones, or the mean.
    min_energy:
        A channel whose energy is at or below this is silent; the servo then stops.
    ild:
        ``"ratio"``: the paper's s = rho (the default); ``"log"``: s = ln rho, whose
        commands are mirror-symmetric (:class:`~auralservo.core.features.LogILDFeature`).
    gain_norm:
        ``"error"``: lambda reads ||e||_inf, as the paper does (the default);
        ``"velocity"``: it reads ||J^+ e||_inf, as ViSP's vpServo does.
    saturation:
        ``"scale"``: one factor on (u, omega) keeps the command's direction (the default);
        ``"clip"``: each input is clipped to its limit, so the robot still turns at speed.
    feedforward:
        A :class:`~auralservo.core.feedforward.FeedForward`: add -J-hat^-1 (de/dt)-hat, the
        source's estimated part of the error rate, to the law. None (the default): the
        paper's law. Its filter is the servo's state, cleared by :meth:`reset`.
    activity:
        An activity detector (:class:`auralservo.sensing.activity.ActivityDetector`):
        through silences the servo holds still (status ``inactive``) instead of servoing
        on the noise, and with its ``subtract`` the noise floor it learns in silences is
        subtracted from both channels before the features, at teaching (:meth:`teach`,
        after :meth:`learn_noise`) and at run time. With its ``silence = "predict"`` the
        law acts through silences on the error predicted from the robot's own commands
        (:mod:`auralservo.core.silence`). None (the default): the paper's law.
    frontback:
        A :class:`~auralservo.core.frontback.FrontBackProbe`: before the law drives, a
        short rotation tells front from back by the sense in which the ILD changes, and a
        source behind is turned to first (status ``probing``). None (the default): the
        paper's passive recovery.
    """

    __hash__ = None  # type: ignore[assignment]  # the desired features change

    def __init__(
        self,
        mics: MicPair,
        task: Task | str = "ild+energy",
        gain: Gain | None = None,
        estimate: EstimateStrategy | None = None,
        limits: VelocityLimits | None = None,
        interaction: InteractionAt | str = InteractionAt.CURRENT,
        min_energy: float = 0.0,
        ild: str = "ratio",
        gain_norm: GainNorm | str = GainNorm.ERROR,
        saturation: str = "scale",
        feedforward: FeedForward | None = None,
        activity: Any = None,
        frontback: FrontBackProbe | None = None,
    ) -> None:
        config = ServoConfig(
            mics,
            task,  # type: ignore[arg-type]
            gain=paper_gain() if gain is None else gain,
            estimate=FixedEstimate() if estimate is None else estimate,
            limits=VelocityLimits() if limits is None else limits,
            interaction=interaction,  # type: ignore[arg-type]
            min_energy=min_energy,
            ild=ild,
            gain_norm=gain_norm,  # type: ignore[arg-type]
            saturation=saturation,
            feedforward=feedforward,
            activity=activity,
            frontback=frontback,
        )
        self._set_config(config)
        self.set_desired(rho=1.0)

    @classmethod
    def from_config(cls, config: ServoConfig) -> Servo:
        """A servo with this configuration and the template's desired features."""
        servo = cls.__new__(cls)
        servo._set_config(config)
        servo.set_desired(rho=1.0)
        return servo

    def _set_config(self, config: ServoConfig) -> None:
        self._config = config
        self._features: tuple[Feature, ...] = config.task.features
        self._desired: dict[str, float | None] = {"rho": 1.0, "energy": None}
        self._untaught = [f.key for f in self._features if f.desired is None]
        # The law's hot path reads these plain attributes (the config is immutable).
        self._names = config.task.names
        self._dofs = config.task.dofs
        self._gain = config.gain
        self._gain_at_zero = float(config.gain(0.0))
        self._on_error = config.gain_norm is GainNorm.ERROR
        self._estimate_fn = config.estimate.estimate
        self._spacing = config.mics.spacing
        self._offset = config.mics.offset
        self._saturate = SATURATIONS[config.saturation]
        self._ff: FeedForwardState | None = (
            None if config.feedforward is None else config.feedforward.start()
        )
        self._act: Any = None if config.activity is None else config.activity.start()
        self._fb: FrontBackState | None = (
            None if config.frontback is None else config.frontback.start()
        )
        self._pred: SilencePrediction | None = (
            SilencePrediction()
            if getattr(config.activity, "silence", "hold") == "predict" else None
        )  # fmt: skip

    def reset(self) -> None:
        """Forget what was heard (filters, trackers) and keep the desired features."""
        if self._ff is not None:
            self._ff.reset()
        if self._act is not None:
            self._act.reset()
        if self._fb is not None:
            self._fb.reset()
        if self._pred is not None:
            self._pred.reset()

    @property
    def noise_floor(self) -> tuple[float, float] | None:
        """The activity detector's noise floor (N_left, N_right); None without one, or
        before a silent window was heard."""
        if self._act is None or not self._act.floor.known:
            return None
        return (self._act.floor.left, self._act.floor.right)

    def learn_noise(self, left: float, right: float) -> None:
        """Average a window heard while the source is known to be silent into the noise
        floor of the activity detector (before :meth:`teach`, at the teaching place)."""
        if self._act is None:
            raise RuntimeError("learn_noise needs an activity detector (activity=...)")
        act = self._config.activity
        self._act.floor.learn(check_energy("left", left), check_energy("right", right),
                              act.period / act.tau)  # fmt: skip

    def __copy__(self) -> Servo:
        """A shallow copy with its own filters: stepping the copy leaves this one alone."""
        twin = Servo.__new__(Servo)
        twin.__dict__.update(self.__dict__)
        for name in _STATE_ATTRS:
            setattr(twin, name, copy.deepcopy(getattr(self, name)))
        return twin

    def _state(self) -> dict[str, Any]:
        """The servo's internal state beyond its desired features (empty for the paper's)."""
        state: dict[str, Any] = {}
        if self._ff is not None:
            state["feedforward"] = self._ff
        if self._act is not None:
            state["activity"] = self._act
        if self._fb is not None:
            state["frontback"] = self._fb
        if self._pred is not None:
            state["prediction"] = self._pred
        return state

    # -- configuration, read-only -------------------------------------------------------
    @property
    def config(self) -> ServoConfig:
        return self._config

    @property
    def mics(self) -> MicPair:
        return self._config.mics

    @property
    def task(self) -> Task:
        """The task with the current desired features."""
        return dataclasses.replace(self._config.task, features=self._features)

    @property
    def gain(self) -> Gain:
        return self._config.gain

    @property
    def estimate(self) -> EstimateStrategy:
        return self._config.estimate

    @property
    def limits(self) -> VelocityLimits:
        return self._config.limits

    @property
    def interaction(self) -> InteractionAt:
        return self._config.interaction

    @property
    def min_energy(self) -> float:
        return self._config.min_energy

    @property
    def ild(self) -> str:
        return self._config.ild

    @property
    def gain_norm(self) -> GainNorm:
        return self._config.gain_norm

    def replace(self, **changes: Any) -> Servo:
        """A new servo with some configuration fields changed and the same desired features."""
        if "ild" in changes and "task" not in changes:
            changes["task"] = self._config.task.with_ild(changes["ild"])
        servo = Servo.from_config(dataclasses.replace(self._config, **changes))
        servo.set_desired(**self._desired_for(servo))
        return servo

    def _desired_for(self, other: Servo) -> dict[str, float]:
        keys = {f.key for f in other._features} | {"rho", "energy"}
        return {k: v for k, v in self._desired.items() if k in keys and v is not None}

    # -- desired features, the servo's state -------------------------------------------
    def set_desired(self, rho: float = 1.0, energy: float | None = None, **values: float) -> None:
        """Set rho* and the desired mean energy E* = (E_left + E_right) / 2.

        Features with other keys take theirs as keyword arguments. Everything is checked
        before anything changes: a rejected call leaves the servo exactly as it was.
        """
        given: dict[str, float] = {"rho": positive("desired rho", rho)}
        if energy is not None:
            given["energy"] = positive("desired energy", energy)
        keys = {f.key for f in self._features}
        for key, value in values.items():
            if key not in keys:
                raise ValueError(f"no feature of this task takes a desired {key!r}")
            given[key] = value if key == "itd" else positive(f"desired {key}", value)
        features = tuple(f.with_desired(given[f.key]) if f.key in given else f
                         for f in self._features)  # fmt: skip
        desired = {**self._desired, **given}
        self._features, self._desired = features, desired
        self._untaught = [f.key for f in features if f.desired is None]

    def teach(self, left: float, right: float, rho: float | None = None) -> None:
        """Learn the desired features from energies measured at the desired pose.

        rho* is the measured E_right / E_left unless ``rho`` is given (the paper sets 1).
        """
        m = Measurement(check_energy("left", left), check_energy("right", right))
        if m.e_left <= self.min_energy or m.e_right <= self.min_energy:
            raise ValueError(
                "cannot teach from silence: both channels need energy above min_energy"
            )
        act = self._config.activity
        if act is not None and act.subtract:
            m = Measurement(*self._act.floor.subtract(m.e_left, m.e_right, act.keep), m.itd)
        if self._act is not None:  # the run's first silences replace the teaching's floor
            self._act.restart(act)
        learned = {f.key: f.learn(m) for f in self._features}
        learned["rho"] = m.rho if rho is None else rho
        learned.setdefault("energy", m.mean_energy)
        self.set_desired(**learned)

    @property
    def desired(self) -> dict[str, float | None]:
        """The desired values by key: rho*, E* (None until taught), and any others."""
        return dict(self._desired)

    # -- dunders: the desired features are part of what a servo is ---------------------
    def __repr__(self) -> str:
        c = self._config
        task = c.task.name or repr(c.task)
        return (
            f"Servo(mics={c.mics!r}, task={task!r}, gain={c.gain!r}, estimate={c.estimate!r}, "
            f"limits={c.limits!r}, interaction={c.interaction.value!r}, "
            f"min_energy={c.min_energy!r}, ild={c.ild!r}, gain_norm={c.gain_norm.value!r}, "
            f"desired={self._desired!r}"
            + (f", saturation={c.saturation!r}" if c.saturation != "scale" else "")
            + (f", feedforward={c.feedforward!r}" if c.feedforward is not None else "")
            + (f", activity={c.activity!r}" if c.activity is not None else "")
            + (f", frontback={c.frontback!r}" if c.frontback is not None else "")
            + "".join(f", {k}_state={v!r}" for k, v in self._state().items())
            + ")"
        )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Servo):
            return NotImplemented
        return (
            self._config == other._config
            and self._desired == other._desired
            and self._features == other._features
            and self._state() == other._state()
        )

    # -- the law ----------------------------------------------------------------------
    def command(self, left: float, right: float, *, itd: float | None = None) -> Command:
        """(u, omega) for the energies of the left and right microphones."""
        return self.step(left, right, itd=itd).command

    def step(self, left: float, right: float, *, itd: float | None = None) -> ServoStep:
        """One control step with its diagnostics (features, error, J, det, gain, status).

        ``itd`` is the window's ITD in seconds (None or NaN: not measured). A task with the
        ITD feature stops for a step without a valid ITD (status ``no_signal``).
        """
        if self._untaught:
            key = self._untaught[0]
            raise RuntimeError(f"desired {key} not set: call set_desired({key}=...) or teach()")
        features = self._features
        config = self._config
        ff = self._ff
        robot_rate = ff.take() if ff is not None else ()
        pred = self._pred
        own_rate = pred.take() if pred is not None else ()
        m = Measurement(check_energy("left", left), check_energy("right", right),
                        math.nan if itd is None else _check_itd(itd))  # fmt: skip
        floor = config.min_energy
        names = self._names
        if m.e_left <= floor and m.e_right <= floor:
            return ServoStep(_ZERO, ServoStatus.NO_SIGNAL, names=names)
        if m.e_left <= floor or m.e_right <= floor:
            return ServoStep(_ZERO, ServoStatus.SILENT_CHANNEL, names=names)
        if self._act is not None:
            act = config.activity
            heard = self._act.update(act, m.e_left, m.e_right)
            if heard and getattr(act, "average", 0.0) > 0.0:
                m = Measurement(*self._act.mean_recent(), m.itd)
            if act.subtract:
                m = Measurement(*self._act.floor.subtract(m.e_left, m.e_right, act.keep), m.itd)
            if act.hold and not heard:
                if pred is not None:
                    cmd = self._predict(pred, ff, robot_rate, own_rate)
                else:
                    cmd = _ZERO if ff is None else self._coast(ff, robot_rate)
                return ServoStep(cmd, ServoStatus.INACTIVE, names=names)
        if self._fb is not None:
            turn = self._fb.step(config.frontback, m.rho, m.mean_energy,  # type: ignore[arg-type]
                                 config.limits.angular)  # fmt: skip
            if turn is not None:
                if ff is not None:
                    ff.reset()  # the robot turns on the spot: what the filter knew is moot
                if pred is not None:
                    pred.reset()
                return ServoStep(Command(*turn), ServoStatus.PROBING, names=names)
        values = tuple([f.value(m) for f in features])
        if m.itd != m.itd and any(v != v for v in values):  # the ITD feature, unmeasured
            return ServoStep(_ZERO, ServoStatus.NO_SIGNAL, names=names)
        errors = tuple([f.error(v) for f, v in zip(features, values)])
        at = config.interaction
        if at is InteractionAt.CURRENT:
            est, rows = self._rows(m.rho, values)
        else:
            desired_values = tuple([f.desired_value for f in features])
            est, rows = self._rows(self._desired["rho"], desired_values)  # type: ignore[arg-type]
            if at is InteractionAt.MEAN and rows is not None:
                est, rows_now = self._rows(m.rho, values)
                rows = (
                    None
                    if rows_now is None
                    else [
                        (0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1])) for a, b in zip(rows, rows_now)
                    ]
                )
        if rows is None:
            return ServoStep(_ZERO, ServoStatus.DEGENERATE, values, errors, estimate=est,
                             names=names)  # fmt: skip

        dofs = self._dofs
        scale = 0.0
        for row in rows:
            scale += row[0] * row[0] + row[1] * row[1]
        if len(dofs) == 2:
            jac = tuple(rows)
        else:
            c = _DOFS.index(dofs[0])
            jac = tuple((row[c],) for row in rows)
        sol = solve(jac, errors, scale)
        if self._on_error:
            norm = max([abs(e) for e in errors])
        else:
            norm = max([abs(q) for q in sol.q])
        lam = self._gain(norm)
        if len(dofs) == 2:
            u, omega = -lam * sol.q[0], -lam * sol.q[1]
        elif dofs[0] == "u":
            u, omega = -lam * sol.q[0], 0.0
        else:
            u, omega = 0.0, -lam * sol.q[0]
        if not (math.isfinite(u) and math.isfinite(omega)):
            return ServoStep(_ZERO, ServoStatus.NUMERICAL, values, errors, jac, sol.determinant,
                             lam, est, names)  # fmt: skip
        if ff is not None:
            u, omega = self._feed_forward(ff, jac, errors, robot_rate, scale, u, omega)
        cmd, saturated = self._saturate(u, omega, config.limits)
        if ff is not None:
            ff.commanded(jac, tuple(cmd[_DOFS.index(q)] for q in dofs), lam)
        if pred is not None:
            act = config.activity
            pred.heard(errors, jac, tuple(cmd[_DOFS.index(q)] for q in dofs), own_rate,
                       act.period, act.predict_tau)  # fmt: skip
        if sol.damped:
            status = ServoStatus.SINGULAR
        elif lam < VANISHING_GAIN_RATIO * self._gain_at_zero and norm > 0.0:
            status = ServoStatus.GAIN_VANISHED
        elif saturated:
            status = ServoStatus.SATURATED
        else:
            status = ServoStatus.OK
        return ServoStep(cmd, status, values, errors, jac, sol.determinant, lam, est, names)

    def _feed_forward(
        self,
        ff: FeedForwardState,
        jac: tuple[tuple[float, ...], ...],
        errors: tuple[float, ...],
        robot_rate: tuple[float, ...],
        scale: float,
        u: float,
        omega: float,
    ) -> tuple[float, float]:
        """(u, omega) - J-hat^-1 w, w the filtered source part of de/dt (core.feedforward)."""
        w = ff.update(self._config.feedforward, errors, robot_rate)  # type: ignore[arg-type]
        q = solve(jac, w, scale).q
        if self._dofs == _DOFS:
            fu, fo = u - q[0], omega - q[1]
        elif self._dofs[0] == "u":
            fu, fo = u - q[0], omega
        else:
            fu, fo = u, omega - q[0]
        return (fu, fo) if math.isfinite(fu) and math.isfinite(fo) else (u, omega)

    def _coast(self, ff: FeedForwardState, robot_rate: tuple[float, ...]) -> Command:
        """Through a silence: the law on the filter's predicted error, -J-hat^-1 (lambda
        e-hat + w) with the last J-hat and gain, for at most the feed-forward's ``coast``
        seconds; then zero (core.feedforward)."""
        config = self._config.feedforward
        if not ff.coasting(config):  # type: ignore[arg-type]
            return _ZERO
        jac, lam = ff.jacobian, ff.gain
        e_hat = ff.predict(config, robot_rate)  # type: ignore[arg-type]
        q = solve(jac, tuple(lam * e + w for e, w in zip(e_hat, ff.rate))).q
        if self._dofs == _DOFS:
            u, omega = -q[0], -q[1]
        elif self._dofs[0] == "u":
            u, omega = -q[0], 0.0
        else:
            u, omega = 0.0, -q[0]
        if not (math.isfinite(u) and math.isfinite(omega)):
            return _ZERO
        cmd, _ = self._saturate(u, omega, self._config.limits)
        ff.commanded(jac, tuple(cmd[_DOFS.index(d)] for d in self._dofs), lam)
        return cmd

    def _predict(
        self,
        pred: SilencePrediction,
        ff: FeedForwardState | None,
        robot_rate: tuple[float, ...],
        own_rate: tuple[float, ...],
    ) -> Command:
        """Through a silence (``activity.silence = "predict"``): the law on the error
        predicted from the robot's own commands, e-hat += J-hat q_dot dt, with the last
        J-hat heard, for at most ``max_silence`` s; with the feed-forward, its coast (the
        same prediction plus the filtered source rate). Then zero (core.silence)."""
        act = self._config.activity
        if not pred.can_predict(act.period, act.max_silence):
            return _ZERO
        if ff is not None:
            pred.silent += act.period
            return self._coast(ff, robot_rate)
        errors = pred.advance(act.period, own_rate)
        jac = pred.jacobian
        sol = solve(jac, errors)
        norm = max([abs(e) for e in errors]) if self._on_error else max([abs(q) for q in sol.q])
        lam = self._gain(norm)
        if self._dofs == _DOFS:
            u, omega = -lam * sol.q[0], -lam * sol.q[1]
        elif self._dofs[0] == "u":
            u, omega = -lam * sol.q[0], 0.0
        else:
            u, omega = 0.0, -lam * sol.q[0]
        if not (math.isfinite(u) and math.isfinite(omega)):
            return _ZERO
        cmd, _ = self._saturate(u, omega, self._config.limits)
        pred.predicted(tuple(cmd[_DOFS.index(d)] for d in self._dofs))
        return cmd

    def _rows(
        self, rho: float, values: tuple[float, ...]
    ) -> tuple[SourceEstimate, list[tuple[float, float]] | None]:
        """Rows of J-hat = L-hat J_r (eq. 41) at the estimate for ``rho``; None if degenerate."""
        spacing = self._spacing
        est = self._estimate_fn(rho, spacing)
        x, y = est.x, est.y
        features = self._features
        for f in features:
            if f.degenerate(x, y, spacing):
                return est, None
        offset = self._offset
        return est, [
            apply_robot_jacobian(f.interaction(v, x, y, spacing), offset)
            for f, v in zip(features, values)
        ]
