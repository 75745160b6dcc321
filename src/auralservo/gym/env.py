"""The single-robot learning environment: a scenario's world behind Gymnasium's Env.

Each episode is the scenario with a start pose, source position and heading, RT60 and
SNR drawn from the declared ranges (:class:`~auralservo.batched.episodes.EpisodeRanges`)
with ``self.np_random``; the scene is the project's own
:class:`~auralservo.simulation.world.SimulatedWorld`, so any scenario file can define the
episodes (rooms, free field, the signal engine if asked). What it observes and how a step
is scored: :mod:`.spaces`. A gated source (``source.gate``) falls silent as the scenario
says; E* is taught from it sounding. Ground truth (distance, bearing, pose) goes in
``info``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import gymnasium
import numpy as np

from ..batched.episodes import (
    Episode,
    EpisodeRanges,
    base_episode,
    check_ranges,
    moving_source,
    scenario_for,
    validity,
)
from ..experiments.build import ScenarioBuild
from ..experiments.schema import Scenario, load_scenario
from ..simulation.listeners import GatedListener
from ..simulation.world import SimulatedWorld
from . import spaces as sp
from .render import top_view

__all__ = ["AuralServoEnv", "DEFAULT_SCENARIO"]

DEFAULT_SCENARIO = "paper-positioning"


def _load(scenario: Scenario | str, engine: str | None) -> Scenario:
    sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
    if not isinstance(sc, Scenario):
        raise TypeError(f"scenario must be a Scenario, a name or a file, got {scenario!r}")
    if engine is not None and sc["engine"] != "freefield" and sc["engine"] != engine:
        sc = sc.with_overrides(engine=engine)
    return sc


class AuralServoEnv(gymnasium.Env):
    """Reach the desired pose in front of a sound source from the two microphones' energies.

    Parameters
    ----------
    scenario:
        A scenario (name, file or :class:`~auralservo.experiments.schema.Scenario`).
        A moving source keeps its trajectory (no source ranges then); a scenario of several
        zones keeps its rooms (no RT60 range then). ``reset(options={"scenario": ...})``
        switches it (the velocity limits must stay the same, as the action space does).
    ranges:
        What is drawn per episode: :class:`~auralservo.batched.episodes.EpisodeRanges` or
        its mapping ``{"start_x": (lo, hi), ...}``; None keeps the scenario's episode.
    engine:
        The acoustic engine for rooms: ``"energy"`` (the default, fast) or ``"signal"``;
        None keeps the scenario's. A free-field scenario stays in free field.
    include_energies, include_command:
        Extra observations (:mod:`.spaces`).
    bearing_weight, wall_penalty:
        The reward's weights (:mod:`.spaces`).
    render_mode:
        None or ``"rgb_array"``: a top view of the room, the source, the robot and its path.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(
        self,
        scenario: Scenario | str = DEFAULT_SCENARIO,
        *,
        ranges: EpisodeRanges | Mapping | None = None,
        engine: str | None = "energy",
        include_energies: bool = False,
        include_command: bool = False,
        bearing_weight: float = 0.5,
        wall_penalty: float = 10.0,
        render_mode: str | None = None,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        if engine not in (None, "energy", "signal"):
            raise ValueError(f"engine must be 'energy', 'signal' or None, got {engine!r}")
        self._init = {"scenario": scenario, "ranges": ranges, "engine": engine,
                      "include_energies": include_energies, "include_command": include_command,
                      "bearing_weight": bearing_weight, "wall_penalty": wall_penalty,
                      "render_mode": render_mode}  # fmt: skip
        self.render_mode = render_mode
        self._engine = engine
        self.ranges = ranges if isinstance(ranges, EpisodeRanges) else EpisodeRanges(ranges)
        self.obs_config = sp.ObservationConfig(bool(include_energies), bool(include_command))
        self.reward_config = sp.RewardConfig(bearing_weight, wall_penalty)
        self._set_scenario(_load(scenario, engine))
        self.observation_space = sp.observation_space(self.obs_config, self.limits)
        self.action_space = sp.action_space(self.limits)
        self._world: SimulatedWorld | None = None
        self._path: list[np.ndarray] = []

    def _set_scenario(self, scenario: Scenario) -> None:
        servo = scenario["servo"]
        limits = (float(servo["linear_limit"]), float(servo["angular_limit"]))
        if hasattr(self, "limits") and limits != self.limits:
            raise ValueError(
                f"scenario {scenario.name!r} has velocity limits {limits}, the environment's "
                f"action space {self.limits}: make a new environment"
            )
        check_ranges(scenario, self.ranges)
        self.limits = limits
        self.scenario = scenario
        self.base = base_episode(scenario, allow_moving=True)
        self._valid = validity(scenario, self.ranges.min_distance)
        self.dt = float(scenario["dt"])
        self.desired_distance = float(scenario["teach"]["distance"])

    # -- Gymnasium API ----------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        if "scenario" in options:
            self._set_scenario(_load(options.pop("scenario"), self._engine))
        episode = options.pop("episode", None)
        if options:
            raise ValueError(f"unknown reset options {sorted(options)}; use scenario, episode")
        if episode is None:
            episode = self.ranges.draw(self.np_random, self.base, self._valid)
        elif not isinstance(episode, Episode):
            raise TypeError(f"options['episode'] must be an Episode, got {episode!r}")
        return self._start(episode, self.np_random.spawn(1)[0])

    def _start(self, episode: Episode, acoustic: np.random.Generator):
        self.episode = episode
        build = ScenarioBuild(scenario_for(self.scenario, episode))
        build.check()
        listener = build.listener(gated=True)  # a gated source falls silent, as in a run
        teacher = listener.active if isinstance(listener, GatedListener) else listener
        world = build.world(listener)
        self._world = world
        self._build = build
        self._acoustic_state = acoustic.bit_generator.state
        self._actions: list[tuple[float, float]] = []
        first = world.reset(acoustic)
        self.desired_energy = float(np.mean(teacher.expected(*build.teach_geometry())))
        self._command = np.zeros((1, 2))
        self._last = None
        self._path = [world.pose]
        self._source_path: list[np.ndarray] = []  # the source at each step (_info)
        obs = self._observe(first)
        return obs, self._info(first, "")

    def step(self, action):
        if self._world is None:
            raise RuntimeError("call reset() before step()")
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != (2,) or not np.isfinite(a).all():
            raise ValueError(f"action must be a finite (u, omega), got {action!r}")
        u, omega = np.clip(a, -np.array(self.limits), np.array(self.limits)).tolist()
        tr = self._world.step((u, omega))
        self._actions.append((u, omega))
        self._command = np.array([[u, omega]])
        self._path.append(self._world.pose)
        ob = tr.observation
        obs = self._observe(ob)
        info = self._info(ob, tr.reason)
        collided = tr.terminated and tr.reason == "collision"
        left = (self._world.steps - len(self._actions)) * self.dt
        r = sp.reward(self.reward_config, np.array([info["distance"]]),
                      np.array([info["bearing"]]), np.array([collided]), self.desired_distance,
                      self.dt, left)  # fmt: skip
        return obs, float(r[0]), bool(tr.terminated), bool(tr.truncated), info

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        if self._world is None:
            raise RuntimeError("call reset() before render()")
        env = self._build.environment
        rooms = [] if env is None else [(tuple(z.origin), tuple(z.size[:2])) for z in env.zones]
        walk = np.array(self._source_path) if moving_source(self.scenario) else None
        return top_view(rooms, self._source, np.array(self._path), self._build.mics.offset,
                        source_path=walk)  # fmt: skip

    # -- pickling: the constructor's arguments, the random state and the episode so far;
    # the world is rebuilt and the episode's actions replayed (the same state exactly) ----
    def __getstate__(self) -> dict[str, Any]:
        state = {"init": self._init, "np_random": self._np_random,
                 "np_random_seed": self._np_random_seed, "scenario": self.scenario}  # fmt: skip
        if self._world is not None:
            state.update(episode=self.episode, acoustic=self._acoustic_state,
                         actions=list(self._actions))  # fmt: skip
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        init = dict(state["init"])
        init["scenario"] = state["scenario"]
        self.__init__(**init)
        if "episode" in state:
            rng = np.random.default_rng()
            rng.bit_generator.state = state["acoustic"]
            self._start(state["episode"], rng)
            for action in state["actions"]:
                self.step(action)
        self._np_random = state["np_random"]
        self._np_random_seed = state["np_random_seed"]

    # -- helpers ----------------------------------------------------------------------
    def _observe(self, ob) -> np.ndarray:
        obs = sp.observe(self.obs_config, np.array([[ob.left, ob.right]]),
                         np.array([self.desired_energy]), self._command, self._last)  # fmt: skip
        self._last = obs
        return obs[0]

    def _info(self, ob, reason: str) -> dict[str, Any]:
        pose = np.asarray(ob.truth.pose, dtype=float)
        off = self._build.mics.offset
        mx, my = pose[0] + off * math.cos(pose[2]), pose[1] + off * math.sin(pose[2])
        sx, sy = (float(v) for v in ob.truth.source)
        self._source = np.array([sx, sy])
        self._source_path.append(self._source)
        b = math.atan2(sy - my, sx - mx) - pose[2]
        return {
            "distance": math.hypot(sx - mx, sy - my),
            "bearing": math.atan2(math.sin(b), math.cos(b)),
            "pose": pose.copy(),
            "source": np.array([sx, sy]),
            "desired_energy": self.desired_energy,
            "reason": reason,
        }
