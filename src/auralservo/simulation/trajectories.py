"""Sound-source trajectories in the horizontal world plane.

World frame REP-103 style: ``x``, ``y`` in metres, headings in radians,
counter-clockwise from +x, wrapped to [-pi, pi).  A trajectory is a pure
function of time: ``position(t)`` has shape ``(2,)`` for a scalar ``t`` and
``t.shape + (2,)`` for an array; ``heading(t)`` (the direction the source
faces, used with a directivity pattern) is a float or ``t.shape``; and
``velocity(t)`` is analytic where available, a central finite difference
otherwise.

Moving sources serve the paper's tracking experiment (Fig. 7); :class:`Wobble`
modulates the emission direction over time like the oscillating UAV of
Sec. VI-D.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "Trajectory",
    "wrap_angle",
    "Static",
    "Waypoints",
    "Circle",
    "Scripted",
    "Wobble",
    "TRAJECTORY_KINDS",
    "make_trajectory",
]

_FD_STEP = 1e-5  # s, central-difference step for velocity()
_MERGE_TOL = 1e-9  # m, consecutive waypoints closer than this are merged


def wrap_angle(a: ArrayLike) -> np.ndarray | float:
    """Wrap angles to [-pi, pi)."""
    w = np.mod(np.asarray(a, dtype=np.float64) + np.pi, 2 * np.pi) - np.pi
    return float(w) if w.ndim == 0 else w


def _time(t: ArrayLike) -> np.ndarray:
    tt = np.asarray(t, dtype=np.float64)
    if not np.all(np.isfinite(tt)):
        raise ValueError("t must be finite")
    return tt


def _scalar_or_array(x: np.ndarray) -> np.ndarray | float:
    return float(x) if x.ndim == 0 else x


def _finite_number(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.number):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return v


def _flag(value: Any, name: str) -> bool:
    if not isinstance(value, bool | np.bool_):
        raise ValueError(f"{name} must be true or false, got {value!r}")
    return bool(value)


def _point(value: Any, name: str) -> np.ndarray:
    try:
        p = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be an (x, y) pair, got {value!r}") from exc
    if p.shape != (2,):
        raise ValueError(f"{name} must be an (x, y) pair, got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return p


@runtime_checkable
class Trajectory(Protocol):
    """A source path: position, facing heading and velocity as functions of time."""

    def position(self, t: ArrayLike) -> np.ndarray:
        """Position (m): shape (2,) for scalar t, t.shape + (2,) otherwise."""
        ...

    def heading(self, t: ArrayLike) -> np.ndarray | float:
        """Facing direction (rad, CCW from +x, in [-pi, pi))."""
        ...

    def velocity(self, t: ArrayLike) -> np.ndarray:
        """Velocity (m/s), shaped like position; central finite difference by default."""
        tt = _time(t)
        return (self.position(tt + _FD_STEP) - self.position(tt - _FD_STEP)) / (2 * _FD_STEP)


@dataclass(frozen=True)
class Static(Trajectory):
    """A source that does not move."""

    position_xy: tuple[float, float] = (0.0, 0.0)
    heading_rad: float = 0.0

    def __init__(self, position: ArrayLike = (0.0, 0.0), heading: float = 0.0) -> None:
        p = _point(position, "position")
        object.__setattr__(self, "position_xy", (float(p[0]), float(p[1])))
        object.__setattr__(
            self, "heading_rad", float(wrap_angle(_finite_number(heading, "heading")))
        )

    def position(self, t: ArrayLike) -> np.ndarray:
        """The fixed position, broadcast over ``t``."""
        if type(t) is float and math.isfinite(t):  # the simulator's per-step call
            return np.array(self.position_xy)
        tt = _time(t)
        return np.broadcast_to(np.array(self.position_xy), tt.shape + (2,)).copy()

    def heading(self, t: ArrayLike) -> np.ndarray | float:
        """The fixed heading, broadcast over ``t``."""
        if type(t) is float and math.isfinite(t):
            return self.heading_rad
        return _scalar_or_array(np.full(_time(t).shape, self.heading_rad))

    def velocity(self, t: ArrayLike) -> np.ndarray:
        """Zero."""
        return np.zeros(_time(t).shape + (2,))


@dataclass(frozen=True, eq=False)
class Waypoints(Trajectory):
    """Piecewise-linear path through ``points`` at constant ``speed`` (m/s).

    Before ``start_time`` the source waits at the first point; after the last
    point it stays there, unless ``loop`` is set, in which case it returns to
    the first point and starts over (a closing segment is added when the last
    point differs from the first).  Consecutive points closer than 1 nm are
    merged; a single distinct point gives a static source.

    Heading: with ``face_motion`` (default) the direction of the current
    segment (the first segment while waiting, the last after arriving);
    otherwise the fixed ``heading`` (default 0).  Giving ``heading`` together
    with ``face_motion=True`` is an error.
    """

    points: np.ndarray
    speed: float
    loop: bool = False
    face_motion: bool = True
    heading_rad: float | None = None
    start_time: float = 0.0
    _cum: np.ndarray = field(init=False, repr=False)
    _dirs: np.ndarray = field(init=False, repr=False)

    def __init__(
        self,
        points: ArrayLike,
        speed: float,
        loop: bool = False,
        face_motion: bool = True,
        heading: float | None = None,
        start_time: float = 0.0,
    ) -> None:
        try:
            pts = np.array(points, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"points must be an (n, 2) array of (x, y), got {points!r}") from exc
        if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] < 1:
            raise ValueError(f"points must have shape (n, 2) with n >= 1, got {pts.shape}")
        if not np.all(np.isfinite(pts)):
            raise ValueError("points must be finite")
        speed = _finite_number(speed, "speed")
        if speed <= 0:
            raise ValueError(f"speed must be > 0 m/s, got {speed}")
        start_time = _finite_number(start_time, "start_time")
        if heading is not None:
            if face_motion:
                raise ValueError("give either face_motion=True or a fixed heading, not both")
            heading = float(wrap_angle(_finite_number(heading, "heading")))
        kept = [pts[0]]
        for q in pts[1:]:  # merge points closer than _MERGE_TOL (zero-length segments)
            if math.hypot(*(q - kept[-1])) > _MERGE_TOL:
                kept.append(q)
        if loop and len(kept) > 1 and math.hypot(*(kept[0] - kept[-1])) > _MERGE_TOL:
            kept.append(kept[0])
        elif loop and len(kept) > 2:
            kept[-1] = kept[0]
        pts = np.array(kept)
        seg = np.diff(pts, axis=0)
        lengths = np.hypot(seg[:, 0], seg[:, 1])
        cum = np.concatenate([[0.0], np.cumsum(lengths)])
        dirs = seg / lengths[:, None] if len(seg) else np.zeros((0, 2))
        pts.setflags(write=False)
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "speed", speed)
        object.__setattr__(self, "loop", _flag(loop, "loop"))
        object.__setattr__(self, "face_motion", _flag(face_motion, "face_motion"))
        object.__setattr__(self, "heading_rad", heading)
        object.__setattr__(self, "start_time", start_time)
        object.__setattr__(self, "_cum", cum)
        object.__setattr__(self, "_dirs", dirs)

    @property
    def length(self) -> float:
        """Path length (m), including the closing segment when looping."""
        return float(self._cum[-1])

    @property
    def duration(self) -> float:
        """Travel time of one pass (s)."""
        return self.length / self.speed

    def _arc(self, tt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Arc length travelled and a 'moving' mask."""
        s = self.speed * (tt - self.start_time)
        if self.loop:
            moving = s >= 0
            s = np.where(moving, np.mod(s, self.length), 0.0)
        else:
            moving = (s >= 0) & (s < self.length)
            s = np.clip(s, 0.0, self.length)
        return s, moving

    def _segment(self, s: np.ndarray) -> np.ndarray:
        nseg = len(self._dirs)
        return np.clip(np.searchsorted(self._cum, s, side="right") - 1, 0, nseg - 1)

    def position(self, t: ArrayLike) -> np.ndarray:
        """Point reached at time ``t``."""
        tt = _time(t)
        if len(self._dirs) == 0:
            return np.broadcast_to(self.points[0], tt.shape + (2,)).copy()
        s, _ = self._arc(tt)
        k = self._segment(s)
        return self.points[k] + (s - self._cum[k])[..., None] * self._dirs[k]

    def velocity(self, t: ArrayLike) -> np.ndarray:
        """``speed`` times the segment direction while moving, zero otherwise."""
        tt = _time(t)
        if len(self._dirs) == 0:
            return np.zeros(tt.shape + (2,))
        s, moving = self._arc(tt)
        k = self._segment(s)
        return np.where(moving[..., None], self.speed * self._dirs[k], 0.0)

    def heading(self, t: ArrayLike) -> np.ndarray | float:
        """Segment direction (``face_motion``) or the fixed heading."""
        tt = _time(t)
        if not self.face_motion or len(self._dirs) == 0:
            h = 0.0 if self.heading_rad is None else self.heading_rad
            return _scalar_or_array(np.full(tt.shape, h))
        s, _ = self._arc(tt)
        d = self._dirs[self._segment(s)]
        return wrap_angle(np.arctan2(d[..., 1], d[..., 0]))


@dataclass(frozen=True, eq=False)
class Circle(Trajectory):
    """Uniform motion on a circle of ``radius`` around ``centre`` at ``speed`` (m/s).

    Counter-clockwise unless ``clockwise``; ``phase`` is the polar angle (rad)
    of the start point at ``t = 0``.  Heading: the tangent (``face_motion``),
    else the fixed ``heading`` (default 0).
    """

    centre: tuple[float, float]
    radius: float
    speed: float
    phase: float = 0.0
    clockwise: bool = False
    face_motion: bool = True
    heading_rad: float = 0.0

    def __init__(
        self,
        centre: ArrayLike,
        radius: float,
        speed: float,
        phase: float = 0.0,
        clockwise: bool = False,
        face_motion: bool = True,
        heading: float = 0.0,
    ) -> None:
        c = _point(centre, "centre")
        radius = _finite_number(radius, "radius")
        if radius <= 0:
            raise ValueError(f"radius must be > 0 m, got {radius}")
        speed = _finite_number(speed, "speed")
        if speed < 0:
            raise ValueError(f"speed must be >= 0 m/s, got {speed}")
        object.__setattr__(self, "centre", (float(c[0]), float(c[1])))
        object.__setattr__(self, "radius", radius)
        object.__setattr__(self, "speed", speed)
        object.__setattr__(self, "phase", _finite_number(phase, "phase"))
        object.__setattr__(self, "clockwise", _flag(clockwise, "clockwise"))
        object.__setattr__(self, "face_motion", _flag(face_motion, "face_motion"))
        object.__setattr__(
            self, "heading_rad", float(wrap_angle(_finite_number(heading, "heading")))
        )

    @property
    def _omega(self) -> float:
        w = self.speed / self.radius
        return -w if self.clockwise else w

    def _angle(self, tt: np.ndarray) -> np.ndarray:
        return self.phase + self._omega * tt

    def position(self, t: ArrayLike) -> np.ndarray:
        """Point on the circle at time ``t``."""
        a = self._angle(_time(t))
        return np.stack(
            [self.centre[0] + self.radius * np.cos(a), self.centre[1] + self.radius * np.sin(a)],
            axis=-1,
        )

    def velocity(self, t: ArrayLike) -> np.ndarray:
        """Analytic tangential velocity."""
        a = self._angle(_time(t))
        rw = self.radius * self._omega
        return np.stack([-rw * np.sin(a), rw * np.cos(a)], axis=-1)

    def heading(self, t: ArrayLike) -> np.ndarray | float:
        """Tangent direction (``face_motion``) or the fixed heading."""
        tt = _time(t)
        if not self.face_motion:
            return _scalar_or_array(np.full(tt.shape, self.heading_rad))
        turn = -np.pi / 2 if self.clockwise else np.pi / 2
        return wrap_angle(self._angle(tt) + turn)


@dataclass(frozen=True, eq=False)
class Scripted(Trajectory):
    """A trajectory given by user functions of time.

    ``fn_position(t)`` returns ``(x, y)`` for a scalar ``t``; with
    ``vectorized=True`` it must also accept an array and return
    ``t.shape + (2,)``, otherwise arrays are evaluated element by element.
    ``fn_heading(t)`` likewise returns radians; ``None`` means a constant 0.
    """

    fn_position: Callable[[Any], Any]
    fn_heading: Callable[[Any], Any] | None = None
    vectorized: bool = False

    def __post_init__(self) -> None:
        if not callable(self.fn_position):
            raise ValueError("fn_position must be callable")
        if self.fn_heading is not None and not callable(self.fn_heading):
            raise ValueError("fn_heading must be callable or None")

    def _eval(
        self, fn: Callable[[Any], Any], tt: np.ndarray, tail: tuple[int, ...], name: str
    ) -> np.ndarray:
        if tt.ndim == 0 or self.vectorized:
            out = np.asarray(fn(float(tt) if tt.ndim == 0 else tt), dtype=np.float64)
        else:
            flat = [np.asarray(fn(float(ti)), dtype=np.float64) for ti in tt.ravel()]
            out = (
                np.array(flat).reshape(tt.shape + flat[0].shape)
                if flat
                else np.zeros(tt.shape + tail)
            )
        if out.shape != tt.shape + tail:
            raise ValueError(
                f"{name} returned shape {out.shape}, expected {tt.shape + tail} for t of shape "
                f"{tt.shape}"
            )
        if not np.all(np.isfinite(out)):
            raise ValueError(f"{name} returned non-finite values")
        return out

    def position(self, t: ArrayLike) -> np.ndarray:
        """``fn_position(t)`` as an array."""
        return self._eval(self.fn_position, _time(t), (2,), "fn_position")

    def heading(self, t: ArrayLike) -> np.ndarray | float:
        """``fn_heading(t)`` wrapped to [-pi, pi), or 0."""
        tt = _time(t)
        if self.fn_heading is None:
            return _scalar_or_array(np.zeros(tt.shape))
        return wrap_angle(self._eval(self.fn_heading, tt, (), "fn_heading"))


@dataclass(frozen=True, eq=False)
class Wobble(Trajectory):
    """Adds a sinusoidal heading oscillation and optional smooth position jitter.

    ``heading(t) = base.heading(t) + amplitude * sin(2 pi rate_hz t + phase)``,
    the modulated emission direction of a hovering UAV (Sec. VI-D).  With
    ``jitter > 0`` (m), each position coordinate gets a smooth random
    displacement of standard deviation ``jitter`` (time average), a sum of 8
    sinusoids with random frequencies in [0.05, ``jitter_rate_hz``] Hz and
    random phases drawn once from ``seed`` (int, Generator or None) at
    construction: the trajectory stays a pure function of ``t``.
    """

    base: Trajectory
    amplitude: float = 0.0
    rate_hz: float = 0.5
    phase: float = 0.0
    jitter: float = 0.0
    jitter_rate_hz: float = 0.5
    seed: Any = None
    _jit: tuple[np.ndarray, np.ndarray, float] | None = field(init=False, repr=False, default=None)

    _N_JITTER = 8

    def __post_init__(self) -> None:
        for name in ("position", "heading", "velocity"):
            if not callable(getattr(self.base, name, None)):
                raise ValueError(f"base must be a Trajectory (missing {name}())")
        amp = _finite_number(self.amplitude, "amplitude")
        rate = _finite_number(self.rate_hz, "rate_hz")
        if amp < 0:
            raise ValueError(f"amplitude must be >= 0 rad, got {amp}")
        if rate < 0:
            raise ValueError(f"rate_hz must be >= 0, got {rate}")
        _finite_number(self.phase, "phase")
        jit = _finite_number(self.jitter, "jitter")
        if jit < 0:
            raise ValueError(f"jitter must be >= 0 m, got {jit}")
        jrate = _finite_number(self.jitter_rate_hz, "jitter_rate_hz")
        if jrate <= 0.05:
            raise ValueError(f"jitter_rate_hz must be > 0.05 Hz, got {jrate}")
        if jit > 0:
            g = (
                self.seed
                if isinstance(self.seed, np.random.Generator)
                else np.random.default_rng(self.seed)
            )
            k = self._N_JITTER
            freqs = g.uniform(0.05, jrate, size=(2, k))
            phases = g.uniform(0.0, 2 * np.pi, size=(2, k))
            object.__setattr__(self, "_jit", (freqs, phases, jit * math.sqrt(2.0 / k)))

    def _offset(self, tt: np.ndarray, derivative: bool = False) -> np.ndarray:
        if self._jit is None:
            return np.zeros(tt.shape + (2,))
        freqs, phases, a = self._jit
        w = 2 * np.pi * freqs  # (2, k)
        arg = w * tt[..., None, None] + phases  # (..., 2, k)
        if derivative:
            return (a * w * np.cos(arg)).sum(axis=-1)
        return (a * np.sin(arg)).sum(axis=-1)

    def position(self, t: ArrayLike) -> np.ndarray:
        """Base position plus the jitter offset."""
        tt = _time(t)
        return np.asarray(self.base.position(tt)) + self._offset(tt)

    def velocity(self, t: ArrayLike) -> np.ndarray:
        """Base velocity plus the analytic jitter derivative."""
        tt = _time(t)
        return np.asarray(self.base.velocity(tt)) + self._offset(tt, derivative=True)

    def heading(self, t: ArrayLike) -> np.ndarray | float:
        """Base heading plus the sinusoidal oscillation."""
        tt = _time(t)
        osc = self.amplitude * np.sin(2 * np.pi * self.rate_hz * tt + self.phase)
        return wrap_angle(np.asarray(self.base.heading(tt)) + osc)


# ---------------------------------------------------------------------------
# Factory
# ---------------------------------------------------------------------------

TRAJECTORY_KINDS: dict[str, tuple[str, ...]] = {
    "static": ("position", "heading"),
    "waypoints": ("points", "speed", "loop", "face_motion", "heading", "start_time"),
    "line": ("start", "end", "speed", "loop", "face_motion", "heading", "start_time"),
    "circle": ("centre", "radius", "speed", "phase", "clockwise", "face_motion", "heading"),
    "wobble": ("base", "amplitude", "rate_hz", "phase", "jitter", "jitter_rate_hz", "seed"),
}

_REQUIRED: dict[str, tuple[str, ...]] = {
    "static": ("position",),
    "waypoints": ("points", "speed"),
    "line": ("start", "end", "speed"),
    "circle": ("centre", "radius", "speed"),
    "wobble": ("base",),
}


def make_trajectory(kind: str, **params: Any) -> Trajectory:
    """Build a trajectory by name (TOML scenarios).

    Kinds and parameters:

    * ``static``: ``position``, ``heading``;
    * ``waypoints``: ``points``, ``speed``, ``loop``, ``face_motion``, ``heading``,
      ``start_time``;
    * ``line``: ``start``, ``end``, ``speed`` (+ the optional waypoint ones;
      ``loop`` goes back and forth);
    * ``circle``: ``centre`` (or ``center``), ``radius``, ``speed``, ``phase``,
      ``clockwise``, ``face_motion``, ``heading``;
    * ``wobble``: ``base`` (a table with its own ``kind``), ``amplitude``,
      ``rate_hz``, ``phase``, ``jitter``, ``jitter_rate_hz``, ``seed``.

    Unknown kinds, unknown or missing parameters raise ValueError naming them.
    """
    if not isinstance(kind, str) or kind.lower() not in TRAJECTORY_KINDS:
        raise ValueError(
            f"unknown trajectory kind {kind!r}; valid kinds: {', '.join(sorted(TRAJECTORY_KINDS))}"
        )
    kind = kind.lower()
    params = dict(params)
    if kind == "circle" and "center" in params:
        if "centre" in params:
            raise ValueError("give 'centre' or 'center', not both")
        params["centre"] = params.pop("center")
    valid = TRAJECTORY_KINDS[kind]
    bad = sorted(set(params) - set(valid))
    if bad:
        raise ValueError(
            f"unknown parameter(s) {', '.join(map(repr, bad))} for trajectory kind {kind!r}; "
            f"valid parameters: {', '.join(valid)}"
        )
    missing = [p for p in _REQUIRED[kind] if p not in params]
    if missing:
        raise ValueError(
            f"missing parameter(s) {', '.join(map(repr, missing))} for trajectory kind {kind!r}"
        )
    if kind == "static":
        return Static(**params)
    if kind == "waypoints":
        return Waypoints(**params)
    if kind == "line":
        start = _point(params.pop("start"), "start")
        end = _point(params.pop("end"), "end")
        return Waypoints(np.vstack([start, end]), **params)
    if kind == "circle":
        return Circle(**params)
    base = params.pop("base")
    if isinstance(base, dict):
        sub = dict(base)
        if "kind" not in sub:
            raise ValueError("wobble 'base' table needs a 'kind' entry")
        base = make_trajectory(sub.pop("kind"), **sub)
    return Wobble(base, **params)
