"""Tasks and the aural servo: features stacked into a task, and the law computed from it.

In the spirit of ViSP's vpServo: a :class:`Task` names the features it stacks and the
robot inputs it drives; a :class:`Servo` holds the microphone pair, the desired features,
the gain and the parameter estimate, and turns each pair of energies into a command.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import NamedTuple

from .estimates import EstimateStrategy, FixedEstimate, SourceEstimate
from .features import EnergyFeature, ILDFeature, Measurement, check_energy
from .gains import Gain, paper_gain
from .geometry import MicPair
from .interaction import apply_robot_jacobian
from .law import Command, VelocityLimits, saturate, solve

__all__ = ["Task", "TASKS", "Servo", "ServoStatus", "ServoStep", "InteractionAt"]

_FEATURES = ("ild", "energy")
_DOFS = ("u", "omega")


@dataclass(frozen=True)
class Task:
    """Which features are stacked (``"ild"``, ``"energy"``) and which inputs they drive."""

    features: tuple[str, ...]
    dofs: tuple[str, ...]

    def __post_init__(self) -> None:
        if not self.features or any(f not in _FEATURES for f in self.features):
            raise ValueError(
                f"features must be a non-empty subset of {_FEATURES}, got {self.features}"
            )
        if len(set(self.features)) != len(self.features):
            raise ValueError(f"features repeated: {self.features}")
        if (
            not self.dofs
            or any(q not in _DOFS for q in self.dofs)
            or len(set(self.dofs)) != len(self.dofs)
        ):
            raise ValueError(f"dofs must be a non-empty subset of {_DOFS}, got {self.dofs}")

    @classmethod
    def preset(cls, name: str) -> Task:
        """A task by name; see :data:`TASKS`."""
        try:
            return TASKS[name]
        except KeyError:
            raise ValueError(f"unknown task {name!r}; choose one of {sorted(TASKS)}") from None

    @property
    def uses_energy(self) -> bool:
        return "energy" in self.features


#: Named tasks: ILD-only orientation (rotation only, Fig. 3) and its 1x2 pseudo-inverse
#: variant, energy-only distance (translation only) and its pseudo-inverse variant, and the
#: combined positioning task of eqs. (40)-(41).
TASKS: dict[str, Task] = {
    "ild": Task(("ild",), ("omega",)),
    "ild-pinv": Task(("ild",), ("u", "omega")),
    "energy": Task(("energy",), ("u",)),
    "energy-pinv": Task(("energy",), ("u", "omega")),
    "ild+energy": Task(("ild", "energy"), ("u", "omega")),
}


class InteractionAt(enum.Enum):
    """Where L-hat is evaluated, as in vpServo: current features, desired ones, or their mean."""

    CURRENT = "current"
    DESIRED = "desired"
    MEAN = "mean"


class ServoStatus(enum.Enum):
    OK = "ok"
    SATURATED = "saturated"
    SINGULAR = "singular"  # damped least squares was used (det of eq. 42 near 0)
    DEGENERATE = "degenerate"  # l-hat^2 + d^2/4 - d x-hat <= 0: stop
    NO_SIGNAL = "no_signal"  # both channels silent: stop
    SILENT_CHANNEL = "silent_channel"  # one channel silent: stop
    NUMERICAL = "numerical"  # a non-finite intermediate: stop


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
    }
)
_ZERO = Command(0.0, 0.0)


@dataclass(frozen=True)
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
        lambda(||e||_inf). Default: the paper's 0.45 exp(-1.5 x).
    estimate:
        How x-hat, y-hat are chosen. Default: the paper's fixed strategy (Fig. 6).
    limits:
        Velocity limits; saturation keeps the command's direction.
    interaction:
        Evaluate L-hat at the current features (the paper), the desired ones, or the mean.
    min_energy:
        A channel whose energy is at or below this is silent; the servo then stops.
    """

    mics: MicPair
    task: Task | str = "ild+energy"
    gain: Gain = field(default_factory=paper_gain)
    estimate: EstimateStrategy = field(default_factory=FixedEstimate)
    limits: VelocityLimits = field(default_factory=VelocityLimits)
    interaction: InteractionAt | str = InteractionAt.CURRENT
    min_energy: float = 0.0

    def __post_init__(self) -> None:
        # The configuration is frozen; only the desired features change, through
        # set_desired() and teach(), which rebuild the feature stack.
        init = object.__setattr__
        if isinstance(self.task, str):
            init(self, "task", Task.preset(self.task))
        init(self, "interaction", InteractionAt(self.interaction))
        init(self, "min_energy", check_energy("min_energy", self.min_energy))
        init(self, "_energy", None)
        self.set_desired(rho=1.0)

    # -- desired features -------------------------------------------------------------
    def set_desired(self, rho: float = 1.0, energy: float | None = None) -> None:
        """Set rho* and the desired mean energy E* = (E_left + E_right) / 2."""
        init = object.__setattr__
        init(self, "_ild", ILDFeature(rho))
        if energy is not None:
            init(self, "_energy", EnergyFeature(energy))
        task: Task = self.task  # type: ignore[assignment]
        stack = tuple(self._ild if name == "ild" else self._energy for name in task.features)
        init(self, "_features", None if None in stack else stack)

    def teach(self, left: float, right: float, rho: float | None = None) -> None:
        """Learn the desired features from energies measured at the desired pose.

        rho* is the measured E_right / E_left unless ``rho`` is given (the paper sets 1).
        """
        m = Measurement(check_energy("left", left), check_energy("right", right))
        if m.e_left <= self.min_energy or m.e_right <= self.min_energy:
            raise ValueError(
                "cannot teach from silence: both channels need energy above min_energy"
            )
        self.set_desired(rho=m.rho if rho is None else rho, energy=m.mean_energy)

    @property
    def desired(self) -> dict[str, float | None]:
        return {
            "rho": self._ild.desired,
            "energy": None if self._energy is None else self._energy.desired,
        }

    # -- the law ----------------------------------------------------------------------
    def command(self, left: float, right: float) -> Command:
        """(u, omega) for the energies of the left and right microphones."""
        return self.step(left, right).command

    def step(self, left: float, right: float) -> ServoStep:
        """One control step with its diagnostics (features, error, J, det, gain, status)."""
        features = self._features
        if features is None:
            raise RuntimeError("desired energy not set: call set_desired(energy=...) or teach()")
        m = Measurement(check_energy("left", left), check_energy("right", right))
        floor = self.min_energy
        if m.e_left <= floor and m.e_right <= floor:
            return ServoStep(_ZERO, ServoStatus.NO_SIGNAL)
        if m.e_left <= floor or m.e_right <= floor:
            return ServoStep(_ZERO, ServoStatus.SILENT_CHANNEL)

        values = tuple([f.value(m) for f in features])
        errors = tuple([v - f.desired_value for f, v in zip(features, values)])
        at = self.interaction
        rho = values[0] if features[0] is self._ild else m.rho
        if at is InteractionAt.CURRENT:
            est, rows = self._rows(rho, features, values)
        else:
            desired_values = tuple(f.desired_value for f in features)
            est, rows = self._rows(self._ild.desired, features, desired_values)
            if at is InteractionAt.MEAN and rows is not None:
                est, rows_now = self._rows(rho, features, values)
                rows = (
                    None
                    if rows_now is None
                    else [
                        (0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1])) for a, b in zip(rows, rows_now)
                    ]
                )
        if rows is None:
            return ServoStep(_ZERO, ServoStatus.DEGENERATE, values, errors, estimate=est)

        dofs = self.task.dofs  # type: ignore[union-attr]
        if len(dofs) == 2:
            jac = tuple(rows)
        else:
            c = _DOFS.index(dofs[0])
            jac = tuple((row[c],) for row in rows)
        sol = solve(jac, errors)
        lam = self.gain(max([abs(e) for e in errors]))
        if len(dofs) == 2:
            u, omega = -lam * sol.q[0], -lam * sol.q[1]
        elif dofs[0] == "u":
            u, omega = -lam * sol.q[0], 0.0
        else:
            u, omega = 0.0, -lam * sol.q[0]
        if not (math.isfinite(u) and math.isfinite(omega)):
            return ServoStep(
                _ZERO, ServoStatus.NUMERICAL, values, errors, jac, sol.determinant, lam, est
            )
        cmd, saturated = saturate(u, omega, self.limits)
        status = (
            ServoStatus.SINGULAR
            if sol.damped
            else (ServoStatus.SATURATED if saturated else ServoStatus.OK)
        )
        return ServoStep(cmd, status, values, errors, jac, sol.determinant, lam, est)

    def _rows(
        self, rho: float, features: tuple, values: tuple[float, ...]
    ) -> tuple[SourceEstimate, list[tuple[float, float]] | None]:
        """Rows of J-hat = L-hat J_r (eq. 41) at the estimate for ``rho``; None if degenerate."""
        spacing = self.mics.spacing
        est = self.estimate.estimate(rho, spacing)
        den = est.x * est.x + est.y * est.y + 0.25 * spacing * spacing - spacing * est.x
        if not (den > 0.0 and est.distance_sq > 0.0):
            return est, None
        offset = self.mics.offset
        return est, [
            apply_robot_jacobian(f.interaction(v, est, spacing), offset)
            for f, v in zip(features, values)
        ]
