"""Episodes drawn from a scenario: start pose, source position and heading, RT60 and SNR.

A scenario file fixes one episode; :class:`EpisodeRanges` declares what is drawn afresh
per episode, uniformly within bounds. Keys left out keep the scenario's value. The draw
rejects (and redraws) episodes whose start leaves the workspace, whose source or teaching
pose leaves the room, or whose start lies within ``min_distance`` of the source.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from ..experiments.build import WALL_MARGIN, ScenarioBuild
from ..experiments.schema import Scenario
from ..simulation.driver import teach_pose
from ..simulation.robot import Unicycle

__all__ = ["Episode", "EpisodeRanges", "RANGE_KEYS", "base_episode", "check_ranges",
           "moving_source", "scenario_for", "screen", "validity"]  # fmt: skip

#: What a range may be declared for (bounds in m, rad, s and dB).
RANGE_KEYS = (
    "start_x", "start_y", "start_theta", "source_x", "source_y", "source_heading",
    "rt60", "snr_db",
)  # fmt: skip
#: Tries before a draw gives up (the ranges then leave too little room).
MAX_TRIES = 1000


@dataclass(frozen=True)
class Episode:
    """One episode's scene: robot start (x, y, theta), source (x, y) and heading, acoustics."""

    start: tuple[float, float, float]
    source: tuple[float, float]
    heading: float
    rt60: float
    snr_db: float


class EpisodeRanges:
    """Uniform bounds ``{key: (low, high)}`` for the keys of :data:`RANGE_KEYS`.

    ``rt60_step`` rounds drawn RT60s to a grid (s), so that the batched world builds one
    room per grid value and shares it between robots. ``min_distance`` (m) keeps the
    start's microphone midpoint that far from the source at least.
    """

    def __init__(
        self,
        ranges: Mapping[str, tuple[float, float]] | None = None,
        *,
        rt60_step: float = 0.05,
        min_distance: float = 0.5,
    ) -> None:
        ranges = dict(ranges or {})
        bounds: dict[str, tuple[float, float]] = {}
        for key, value in ranges.items():
            if key not in RANGE_KEYS:
                raise ValueError(f"ranges: unknown key {key!r}; choose from {RANGE_KEYS}")
            try:
                lo, hi = (float(v) for v in value)
            except (TypeError, ValueError):
                raise ValueError(f"ranges[{key!r}] must be (low, high), got {value!r}") from None
            if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
                raise ValueError(f"ranges[{key!r}] must be finite with low <= high, got {value!r}")
            if key == "rt60" and lo < 0:
                raise ValueError(f"ranges['rt60'] must be >= 0 s, got {value!r}")
            bounds[key] = (lo, hi)
        if not (math.isfinite(rt60_step) and rt60_step > 0):
            raise ValueError(f"rt60_step must be finite and > 0 s, got {rt60_step!r}")
        if not (math.isfinite(min_distance) and min_distance >= 0):
            raise ValueError(f"min_distance must be finite and >= 0 m, got {min_distance!r}")
        self.bounds = bounds
        self.rt60_step = float(rt60_step)
        self.min_distance = float(min_distance)

    def __repr__(self) -> str:
        return (f"EpisodeRanges({self.bounds!r}, rt60_step={self.rt60_step}, "
                f"min_distance={self.min_distance})")  # fmt: skip

    def draw(self, rng: np.random.Generator, base: Episode, valid: Callable[[Episode], bool],
             tries: int = MAX_TRIES) -> Episode:  # fmt: skip
        """One episode: every declared key drawn in :data:`RANGE_KEYS` order, then checked
        (at most ``tries`` draws)."""
        if not self.bounds:
            return base
        for _ in range(tries):
            ep = self.propose(rng, base)
            if valid(ep):
                return ep
        raise ValueError(
            f"ranges: no valid episode in {MAX_TRIES} draws (start inside the walls, source "
            f"and teaching pose inside the room, start >= {self.min_distance} m from the source)"
        )

    def propose(self, rng: np.random.Generator, base: Episode) -> Episode:
        """One try of :meth:`draw`, unchecked: the declared keys drawn in
        :data:`RANGE_KEYS` order (``base`` itself when none is declared)."""
        if not self.bounds:
            return base
        v = {k: rng.uniform(*self.bounds[k]) if k in self.bounds else None for k in RANGE_KEYS}
        rt60 = base.rt60 if v["rt60"] is None else self._grid(v["rt60"])
        return Episode(
            start=(
                base.start[0] if v["start_x"] is None else float(v["start_x"]),
                base.start[1] if v["start_y"] is None else float(v["start_y"]),
                base.start[2] if v["start_theta"] is None else float(v["start_theta"]),
            ),
            source=(
                base.source[0] if v["source_x"] is None else float(v["source_x"]),
                base.source[1] if v["source_y"] is None else float(v["source_y"]),
            ),
            heading=base.heading if v["source_heading"] is None else float(
                v["source_heading"]),  # fmt: skip
            rt60=rt60,
            snr_db=base.snr_db if v["snr_db"] is None else float(v["snr_db"]),
        )

    def _grid(self, rt60: float) -> float:
        return round(round(rt60 / self.rt60_step) * self.rt60_step, 6)


def moving_source(scenario: Scenario) -> bool:
    """Whether the scenario's source moves (any trajectory but ``static``)."""
    return scenario["source"]["trajectory"].get("kind") != "static"


def check_ranges(scenario: Scenario, ranges: EpisodeRanges) -> None:
    """ValueError where ``ranges`` draw what the scenario fixes: a moving source's position
    or heading (its trajectory holds them), or one RT60 for several zones (or none)."""
    bounds = ranges.bounds
    if moving_source(scenario) and any(k.startswith("source") for k in bounds):
        raise ValueError(f"scenario {scenario.name!r} has a moving source: its ranges "
                         "cannot draw the source's position or heading")  # fmt: skip
    if len(scenario["environment"]["zones"]) != 1 and "rt60" in bounds:
        raise ValueError(f"scenario {scenario.name!r} has several zones (or none): its "
                         "ranges cannot draw one RT60")  # fmt: skip


def base_episode(scenario: Scenario, allow_moving: bool = False) -> Episode:
    """The episode a scenario file describes. Its source must be static unless
    ``allow_moving``; a moving source's episode holds its position and heading at t = 0."""
    traj = scenario["source"]["trajectory"]
    if moving_source(scenario):
        if not allow_moving:
            raise ValueError(f"episodes need a static source; scenario {scenario.name!r} has "
                             f"{traj.get('kind')!r}")  # fmt: skip
        build = ScenarioBuild(scenario)
        xy = np.asarray(build.source.trajectory.position(0.0), dtype=float)
        heading = float(build.source.trajectory.heading(0.0))
        traj = {"position": [float(xy[0]), float(xy[1])], "heading": heading}
    zones = scenario["environment"]["zones"]
    snr = scenario["acoustics"]["snr_db"]
    rt60 = 0.0
    if len(zones) == 1:
        rt60 = float(zones[0]["rt60"])
        if math.isfinite(zones[0]["snr_db"]):
            snr = zones[0]["snr_db"]
    pos = traj.get("position", [0.0, 0.0])
    return Episode(tuple(float(v) for v in scenario["robot"]["start"]),  # type: ignore[arg-type]
                   (float(pos[0]), float(pos[1])), float(traj.get("heading", 0.0)),
                   rt60, float(snr))  # fmt: skip


def scenario_for(scenario: Scenario, episode: Episode) -> Scenario:
    """The scenario with this episode's start, source, RT60 and SNR. A moving source keeps
    its trajectory (its episodes draw no source position)."""
    changes: dict = {"robot.start": list(episode.start), "acoustics.snr_db": episode.snr_db}
    if not moving_source(scenario):
        changes["source.trajectory"] = {"kind": "static", "position": list(episode.source),
                                        "heading": episode.heading}  # fmt: skip
    zones = scenario["environment"]["zones"]
    if len(zones) == 1:
        zone = dict(zones[0])
        if zone["rt60"] > 0 or episode.rt60 > 0:
            zone["rt60"] = episode.rt60
            zone["materials"] = ""
        zone["snr_db"] = math.inf
        changes["environment.zones"] = [zone]
    return scenario.with_overrides(**changes)


def validity(scenario: Scenario, min_distance: float) -> Callable[[Episode], bool]:
    """``valid(episode)``: start clear of the walls, source and teaching pose in the room."""
    build = ScenarioBuild(scenario)
    inside = build.inside
    env = build.environment
    mics = build.mics
    robot = Unicycle(mics)
    distance = scenario["teach"]["distance"]

    def in_room(x: float, y: float, margin: float) -> bool:
        if env is None:
            return True
        return any(z.origin[0] + margin <= x <= z.origin[0] + z.size[0] - margin
                   and z.origin[1] + margin <= y <= z.origin[1] + z.size[1] - margin
                   for z in env.zones)  # fmt: skip

    def valid(ep: Episode) -> bool:
        start = np.array(ep.start)
        if inside is not None and not inside(start):
            return False
        if not in_room(ep.source[0], ep.source[1], 0.2):
            return False
        teach = teach_pose(np.array(ep.source), ep.heading, distance, mics).as_array()
        if inside is not None and not inside(teach):
            return False
        mid = robot.microphones_xyz(start)[:, :2].mean(axis=0)
        return math.hypot(mid[0] - ep.source[0], mid[1] - ep.source[1]) >= min_distance

    return valid


#: How far inside every bound :func:`screen` wants an episode (m): well beyond the
#: rounding differences between its vectorized geometry and :func:`validity`'s.
SCREEN_SLACK = 1e-9


def screen(scenario: Scenario, min_distance: float
           ) -> Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]:  # fmt: skip
    """``clear(starts, sources, headings)`` ((k, 3), (k, 2), (k,)): a quick, conservative
    :func:`validity` over k episodes at once. True where the episode is valid with
    :data:`SCREEN_SLACK` to spare on every bound (start, microphones and teaching pose
    inside one zone's inner box, source 0.2 m inside a zone, the start's microphone
    midpoint ``min_distance`` from the source), so that :func:`validity` accepts it too;
    False where :func:`validity` must decide (near a bound, in a doorway, outside)."""
    build = ScenarioBuild(scenario)
    env = build.environment
    mics = build.mics
    distance = float(scenario["teach"]["distance"])
    eps = SCREEN_SLACK
    if env is None:
        lo = np.full((1, 2), -np.inf)
        hi = np.full((1, 2), np.inf)
    else:
        lo = np.array([z.origin[:2] for z in env.zones], dtype=float)
        hi = lo + np.array([z.size[:2] for z in env.zones], dtype=float)

    def in_boxes(x: np.ndarray, y: np.ndarray, margin: float) -> np.ndarray:
        m = margin + eps
        return ((x[:, None] >= lo[:, 0] + m) & (x[:, None] <= hi[:, 0] - m)
                & (y[:, None] >= lo[:, 1] + m) & (y[:, None] <= hi[:, 1] - m)).any(axis=1)

    def clear_pose(x: np.ndarray, y: np.ndarray, th: np.ndarray) -> np.ndarray:
        c, s = np.cos(th), np.sin(th)
        mx, my = x + mics.offset * c, y + mics.offset * s
        hx, hy = -0.5 * mics.spacing * s, 0.5 * mics.spacing * c
        return (in_boxes(x, y, WALL_MARGIN) & in_boxes(mx + hx, my + hy, WALL_MARGIN)
                & in_boxes(mx - hx, my - hy, WALL_MARGIN))  # fmt: skip

    def clear(starts: np.ndarray, sources: np.ndarray, headings: np.ndarray) -> np.ndarray:
        x, y, th = starts[:, 0], starts[:, 1], starts[:, 2]
        sx, sy = sources[:, 0], sources[:, 1]
        ok = in_boxes(sx, sy, 0.2)
        if env is None:
            ok[:] = True
        else:  # the teaching pose (teach_pose), facing the source
            tth = np.arctan2(np.sin(headings + math.pi), np.cos(headings + math.pi))
            tx = sx + distance * np.cos(headings) - mics.offset * np.cos(tth)
            ty = sy + distance * np.sin(headings) - mics.offset * np.sin(tth)
            ok &= clear_pose(x, y, th) & clear_pose(tx, ty, tth)
        mid_x, mid_y = x + mics.offset * np.cos(th), y + mics.offset * np.sin(th)
        return ok & (np.hypot(mid_x - sx, mid_y - sy) >= min_distance + eps)

    return clear
