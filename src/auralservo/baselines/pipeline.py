"""The localize-then-move pipeline: find the source, then drive to a pose in front of it.

The classic sound-source-localization approach, against which the paper argues:

1. **Direction** from the window's ITD (GCC-PHAT, :mod:`auralservo.sensing.itd`), by the
   far-field model (:mod:`.doa`).
2. **Front or back**, which two microphones cannot tell: the robot listens, turns in place
   by a known angle towards the source's side, listens again and keeps the hypothesis that
   predicts the new ITD (:func:`.doa.front_back_from_probe`), probing again while the
   decision's margin is small. Afterwards it keeps, each window, the bearing (phi or
   pi - phi) nearer to where its own estimate of the source predicts it.
3. **Distance** from the mean energy against the E* taught at the desired distance, with
   inverse-square spreading (:mod:`.ranging`).
4. **Where the source is**: each window gives a fix in the robot's odometry frame (the
   integral of its own commands); the estimate is the coordinate-wise median of the last
   ``history`` fixes, which rejects GCC-PHAT's outliers.
5. **Go to pose**: the goal is the pose at the desired distance from the estimated source,
   facing it, on the current line of sight; Astolfi's controller (:mod:`.astolfi`) drives
   the wheel axis there, turning in place first while the goal is more than
   ``turn_first`` off the heading; u and omega are clipped to the limits separately. On
   the wheel axis's line of sight Astolfi's beta is 0 and the law reduces to
   u = k_r r, omega = k_alpha alpha; the goal slides as the estimate improves, which
   matters: the reverberant field makes far sources sound near, so the first goals fall
   short, and ranging is exact only at the taught distance. ``fixed_approach=True`` fixes
   the approach direction when the source is first located (and again when the estimate
   moves by more than ``relocate``), the textbook go-to-pose; on the tuning starts it did
   the same (see the README).

:class:`LocalizeThenMove` answers :func:`auralservo.loop.drive` like a servo does:
``step(left, right, itd=...)`` returns a :class:`~auralservo.core.servo.ServoStep`. It keeps
state (its phase, odometry and fixes): use a new one, or :meth:`reset`, per episode.
"""

from __future__ import annotations

import math
import statistics
from collections import deque
from dataclasses import dataclass, field
from typing import NamedTuple

from ..core.features import check_energy
from ..core.geometry import MicPair
from ..core.law import Command, VelocityLimits
from ..core.servo import ServoStatus, ServoStep
from .astolfi import AstolfiGains, astolfi_command
from .doa import bearing_candidates, front_back_from_probe, itd_to_sine, wrap
from .ranging import range_from_energy

__all__ = ["PipelineSettings", "PipelineTask", "LocalizeThenMove"]


@dataclass(frozen=True)
class PipelineSettings:
    """The pipeline's settings (see the module docstring); the defaults are the tuned ones."""

    gains: AstolfiGains = field(default_factory=AstolfiGains)
    probe_rate: float = 0.8  # rad/s, the in-place turn of a probe
    probe_steps: int = 6  # control periods of one probe turn
    listen_steps: int = 7  # windows heard at rest before and after a probe (median)
    max_probes: int = 4
    min_margin: float = 0.1  # of the front/back decision, in units of sin(phi)
    history: int = 5  # fixes in the median
    goal_radius: float = 0.15  # m: closer, it faces the source and ranges along its heading
    turn_first: float = math.pi / 3  # goal further off the heading: turn in place first
    endfire: float = 0.95  # |sin(phi)| above this: no new fix (front and back too close)
    fixed_approach: bool = False  # True: approach along the first line of sight
    relocate: float = 0.5  # m: with fixed_approach, fixed again beyond this move
    reverse_within: float = 1.0  # m: a goal behind and this close is reached in reverse

    def __post_init__(self) -> None:
        for name in ("probe_rate", "min_margin", "goal_radius", "relocate", "reverse_within",
                     "turn_first", "endfire"):  # fmt: skip
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be finite and > 0, got {v}")
        for name in ("probe_steps", "listen_steps", "max_probes", "history"):
            v = getattr(self, name)
            if isinstance(v, bool) or int(v) != v or v < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {v!r}")


class PipelineTask(NamedTuple):
    """What :func:`~auralservo.loop.drive` reads of a controller's task."""

    names: tuple[str, ...] = ("bearing", "range")
    uses_energy: bool = True
    name: str = "localize-then-move"


_LISTEN, _PROBE, _CHECK, _TRACK = "listen", "probe", "check", "track"


class LocalizeThenMove:
    """The localize-then-move baseline (see the module docstring).

    Parameters
    ----------
    mics:
        The microphone pair (spacing for the DOA, offset for the fixes).
    dt:
        The control period, s: the odometry integrates the commands over it.
    desired_distance:
        l*, the distance at which E* is taught and at which the robot should stop, m.
    limits:
        Velocity limits; u and omega are clipped separately.
    settings:
        :class:`PipelineSettings`.
    """

    def __init__(
        self,
        mics: MicPair,
        dt: float,
        desired_distance: float,
        limits: VelocityLimits | None = None,
        settings: PipelineSettings | None = None,
    ) -> None:
        if not isinstance(mics, MicPair):
            raise TypeError(f"mics must be a MicPair, got {mics!r}")
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be finite and > 0, got {dt}")
        if not (math.isfinite(desired_distance) and desired_distance > 0):
            raise ValueError(f"desired_distance must be finite and > 0, got {desired_distance}")
        self.mics = mics
        self.dt = float(dt)
        self.desired_distance = float(desired_distance)
        self.limits = limits if limits is not None else VelocityLimits()
        self.settings = settings if settings is not None else PipelineSettings()
        self.task = PipelineTask()
        self.uses_itd = True  # its DOA comes from the ITD
        self.desired_energy: float | None = None
        self.reset()

    # -- teaching, as a servo is taught ----------------------------------------------------
    def set_desired(self, rho: float = 1.0, energy: float | None = None, **_: float) -> None:
        """E*, the mean energy heard at the desired distance (rho* is not used)."""
        if energy is not None:
            self.desired_energy = check_energy("desired energy", energy)

    @property
    def desired(self) -> dict[str, float | None]:
        """The desired values by key, as a servo reports them (rho* is not used: 1)."""
        return {"rho": 1.0, "energy": self.desired_energy}

    def teach(self, left: float, right: float, rho: float | None = None) -> None:
        """Learn E* from the energies heard at the desired pose."""
        e = 0.5 * check_energy("left", left) + 0.5 * check_energy("right", right)
        if not e > 0:
            raise ValueError("cannot teach from silence: the energies must be > 0")
        self.desired_energy = e

    def reset(self) -> None:
        """Forget the episode: phase, odometry, fixes."""
        self.phase = _LISTEN
        self.pose = (0.0, 0.0, 0.0)  # odometry: the wheel axis, from the commands
        self._heard: list[float] = []
        self._sine_before = math.nan
        self._turned = 0.0
        self._turn_rate = 0.0
        self._probe_k = 0
        self.probes = 0
        self.front: bool | None = None
        self._fixes: deque[tuple[float, float]] = deque(maxlen=self.settings.history)
        self.source: tuple[float, float] | None = None  # estimate, odometry frame
        self._anchor: tuple[float, float] | None = None
        self._approach = 0.0

    # -- the loop ----------------------------------------------------------------------------
    def command(self, left: float, right: float, *, itd: float | None = None) -> Command:
        return self.step(left, right, itd=itd).command

    def step(self, left: float, right: float, *, itd: float | None = None) -> ServoStep:
        """One window in, one command out (same contract as :meth:`Servo.step`)."""
        if self.desired_energy is None:
            raise RuntimeError("desired energy not set: call set_desired(energy=...) or teach()")
        energy = 0.5 * check_energy("left", left) + 0.5 * check_energy("right", right)
        sine = itd_to_sine(math.nan if itd is None else float(itd), self.mics.spacing)
        if sine != sine or not energy > 0:
            return self._act(0.0, 0.0, ServoStatus.NO_SIGNAL)
        s = self.settings
        if self.phase == _LISTEN:
            return self._listen(sine, after_probe=False)
        if self.phase == _PROBE:
            self._probe_k += 1
            if self._probe_k >= s.probe_steps:
                self.phase, self._heard = _CHECK, []
            self._turned += self._turn_rate * self.dt
            return self._act(0.0, self._turn_rate, ServoStatus.OK)
        if self.phase == _CHECK:
            return self._listen(sine, after_probe=True)
        return self._track(sine, energy)

    def _listen(self, sine: float, after_probe: bool) -> ServoStep:
        s = self.settings
        self._heard.append(sine)
        if len(self._heard) < s.listen_steps:
            return self._act(0.0, 0.0, ServoStatus.OK)
        heard = self._heard[1:] if after_probe and len(self._heard) > 1 else self._heard
        now = statistics.median(heard)
        if after_probe:
            front, margin = front_back_from_probe(self._sine_before, now, self._turned)
            if margin >= s.min_margin or self.probes >= s.max_probes:
                self.front, self.phase = front, _TRACK
                return self._act(0.0, 0.0, ServoStatus.OK)
        # (another) probe: turn towards the source's side (clockwise when it is on the right),
        # the side heard first: a later median may be an outlier's
        self._sine_before = now
        self._turned = 0.0
        if not self.probes:
            self._turn_rate = -s.probe_rate if now > 0 else s.probe_rate
        self._probe_k = 0
        self.probes += 1
        self.phase = _PROBE
        return self._act(0.0, 0.0, ServoStatus.OK)

    def _midpoint(self) -> tuple[float, float]:
        x, y, th = self.pose
        off = self.mics.offset
        return x + off * math.cos(th), y + off * math.sin(th)

    def _track(self, sine: float, energy: float) -> ServoStep:
        s = self.settings
        mx, my = self._midpoint()
        th = self.pose[2]
        front, back = bearing_candidates(sine)
        if self.source is None:  # just decided, at rest: the probe's hemisphere
            phi = front if self.front else back
        else:  # the candidate nearer to where the estimate says the source is
            predicted = wrap(th - math.atan2(self.source[1] - my, self.source[0] - mx))
            phi = min((front, back), key=lambda p: abs(wrap(p - predicted)))
        r = range_from_energy(energy, self.desired_energy, self.desired_distance)
        direction = th - phi  # phi is clockwise from forward
        if self.source is None or abs(sine) <= s.endfire:
            self._fixes.append((mx + r * math.cos(direction), my + r * math.sin(direction)))
        sx = statistics.median(p[0] for p in self._fixes)
        sy = statistics.median(p[1] for p in self._fixes)
        self.source = (sx, sy)
        if (not s.fixed_approach or self._anchor is None
                or math.dist(self._anchor, self.source) > s.relocate):  # fmt: skip
            # from the wheel axis: on its line of sight Astolfi's beta is 0 at every step
            self._anchor = self.source
            self._approach = math.atan2(sy - self.pose[1], sx - self.pose[0])
        back_off = self.desired_distance + self.mics.offset
        goal = (sx - back_off * math.cos(self._approach), sy - back_off * math.sin(self._approach),
                self._approach)  # fmt: skip
        to_source = wrap(math.atan2(sy - my, sx - mx) - th)
        distance = math.hypot(sx - mx, sy - my)
        if math.hypot(goal[0] - self.pose[0], goal[1] - self.pose[1]) < s.goal_radius:
            # at the goal, whose direction the estimate's noise makes erratic: face the
            # source and range along the heading
            u = s.gains.k_r * (distance - self.desired_distance) * max(math.cos(to_source), 0.0)
            omega = s.gains.k_alpha * to_source
        else:
            u, omega = astolfi_command(self.pose, goal, s.gains, s.reverse_within,
                                       s.turn_first)  # fmt: skip
        return self._act(u, omega, ServoStatus.OK, (-phi, r), (to_source, distance -
                         self.desired_distance))  # fmt: skip

    def _act(
        self,
        u: float,
        omega: float,
        status: ServoStatus,
        features: tuple[float, ...] = (),
        error: tuple[float, ...] = (),
    ) -> ServoStep:
        lim = self.limits
        cu = min(max(u, -lim.linear), lim.linear)
        co = min(max(omega, -lim.angular), lim.angular)
        if not (math.isfinite(cu) and math.isfinite(co)):
            cu, co, status = 0.0, 0.0, ServoStatus.NUMERICAL
        elif (cu, co) != (u, omega) and status is ServoStatus.OK:
            status = ServoStatus.SATURATED
        self._integrate(cu, co)
        return ServoStep(Command(cu, co), status, features, error, gain=1.0 if features else 0.0,
                         names=self.task.names)  # fmt: skip

    def _integrate(self, u: float, omega: float) -> None:
        """Odometry: the exact arc of (u, omega) over one period, as the robot moves."""
        x, y, th = self.pose
        dt = self.dt
        if abs(omega) < 1e-9:
            mid = th + 0.5 * omega * dt
            x, y = x + u * dt * math.cos(mid), y + u * dt * math.sin(mid)
        else:
            rr = u / omega
            x += rr * (math.sin(th + omega * dt) - math.sin(th))
            y -= rr * (math.cos(th + omega * dt) - math.cos(th))
        self.pose = (x, y, wrap(th + omega * dt))
