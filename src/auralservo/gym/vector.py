"""The batched world as a native ``gymnasium.vector.VectorEnv`` (autoreset: next step).

``gymnasium.make_vec("auralservo/AuralServo-v0", num_envs=N,
vectorization_mode="vector_entry_point")`` gives it. Every sub-environment is one robot of
a :class:`~auralservo.batched.world.BatchedWorld`: the same observations and rewards as
:class:`~.env.AuralServoEnv` (:mod:`.spaces`' formulas, to rounding), the world stepped
in one compiled call and the step's outputs computed in another (:mod:`._step_kernel`).
A robot whose episode ended is reset at the next step, whose action it ignores (Gymnasium's
``AutoresetMode.NEXT_STEP``): that step returns its first observation, reward 0 and
neither terminated nor truncated.

With ``render_mode="rgb_array"``, :meth:`~AuralServoVectorEnv.render` returns a tuple of
frames, one per sub-environment (Gymnasium's vector convention, which its
``RecordVideo`` and ``HumanRendering`` vector wrappers tile): each the single
environment's top view (:func:`.render.top_view`) of the room, that robot's source (a
moving one's path so far too) and its path since its episode began. Each frame is drawn
by matplotlib (tens of ms): render a few robots' environments, not thousands.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ..batched.episodes import EpisodeRanges
from ..batched.world import COLLISION, TIMEOUT, BatchedWorld
from ..experiments.schema import Scenario
from . import _step_kernel as sk
from . import spaces as sp
from .env import DEFAULT_SCENARIO, _load
from .render import top_view

__all__ = ["AuralServoVectorEnv"]

_NONE = np.zeros(0, dtype=np.int64)

#: When rendering, the poses of steps before every robot's current episode are dropped
#: once there are this many.
TRACE_TRIM = 256


class AuralServoVectorEnv(VectorEnv):
    """``num_envs`` robots of one batched world (see the module doc).

    ``mode`` is the batched world's: ``"full"`` (the energy engine's model per pose) or
    ``"fast"`` (the reflections from a per-episode grid, the fluctuation's covariance from
    a per-episode table: see :mod:`auralservo.batched.world`). The other parameters are those
    of :class:`~.env.AuralServoEnv`; the scenario must have one room, and a moving source
    needs the full mode (:class:`~auralservo.batched.world.BatchedWorld`). ``info`` holds
    each robot's distance, bearing, pose and source position.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": ["rgb_array"],
                "render_fps": 20}

    def __init__(
        self,
        num_envs: int = 1,
        scenario: Scenario | str = DEFAULT_SCENARIO,
        *,
        ranges: EpisodeRanges | Mapping | None = None,
        mode: str = "full",
        include_energies: bool = False,
        include_command: bool = False,
        bearing_weight: float = 0.5,
        wall_penalty: float = 10.0,
        render_mode: str | None = None,
        engine: str | None = "energy",
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        if engine != "energy":
            raise ValueError("the vector environment runs the energy engine only")
        self.world = BatchedWorld(_load(scenario, "energy"), int(num_envs), ranges=ranges,
                                  mode=mode)  # fmt: skip
        sc = self.world.scenario
        self.num_envs = self.world.n
        self.limits = (float(sc["servo"]["linear_limit"]), float(sc["servo"]["angular_limit"]))
        self.obs_config = sp.ObservationConfig(bool(include_energies), bool(include_command))
        self.reward_config = sp.RewardConfig(bearing_weight, wall_penalty)
        self.single_observation_space = sp.observation_space(self.obs_config, self.limits)
        self.single_action_space = sp.action_space(self.limits)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = render_mode
        self._trace: list[np.ndarray] = []  # poses per step, when rendering
        self._began = np.zeros(self.num_envs, dtype=np.int64)  # each episode's first step
        self.desired_distance = float(sc["teach"]["distance"])
        self.dt = self.world.dt
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self._n_ended = 0  # robots in self._autoreset
        self._command = np.zeros((self.num_envs, 2))
        self._last: np.ndarray | None = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if options:
            raise ValueError(f"unknown reset options {sorted(options)}")
        world_seed = int(self.np_random.integers(2**63))
        self.world.reset(world_seed)
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self._n_ended = 0
        self._command = np.zeros((self.num_envs, 2))
        self._last = None
        obs = self._observe()
        if self.render_mode is not None:
            self._trace = [self.world.pose.copy()]
            self._began[:] = 0
        return obs, self._info()

    def step(self, actions):
        n = self.num_envs
        a = np.asarray(actions, dtype=np.float64).reshape(n, 2)
        ended = self._autoreset
        cmd = np.empty((n, 2))
        if not sk.actions_into(a, self.limits[0], self.limits[1], ended, cmd):
            raise ValueError("actions must be finite")
        self.world.step(cmd)
        self._command = cmd
        done = np.flatnonzero(ended) if self._n_ended else _NONE
        if done.size:  # their commands are already zero (actions_into)
            self.world.reset_robots(done)
        obs = self._observe()
        w = self.world
        reward = np.empty(n)
        terminated = np.empty(n, dtype=bool)
        truncated = np.empty(n, dtype=bool)
        distance = np.empty(n)
        bearing = np.empty(n)
        rc = self.reward_config
        self._n_ended = sk.outcomes_into(
            w.pose, w.source, w.mics.offset, w.status, COLLISION, TIMEOUT, ended, w.steps,
            w.limit, self.dt, self.desired_distance, rc.bearing_weight, rc.wall_penalty,
            reward, terminated, truncated, distance, bearing)  # fmt: skip
        info = {"distance": distance, "bearing": bearing, "pose": w.pose.copy(),
                "source": w.source[:, :2].copy()}
        self._autoreset = terminated | truncated
        if self.render_mode is not None and self._trace:
            self._trace.append(self.world.pose.copy())
            self._began[done] = len(self._trace) - 1
            cut = int(self._began.min())
            if cut >= TRACE_TRIM:  # steps that no episode in progress needs
                del self._trace[:cut]
                self._began -= cut
        return obs, reward, terminated, truncated, info

    def render(self) -> tuple[np.ndarray, ...] | None:
        """One (height, width, 3) uint8 frame per sub-environment (module doc), or None
        without a render mode."""
        if self.render_mode != "rgb_array":
            return None
        if not self._trace:
            raise RuntimeError("call reset() before render()")
        zone = self.world.scenario["environment"]["zones"][0]
        rooms = [(tuple(float(v) for v in zone["origin"][:2]),
                  tuple(float(v) for v in zone["size"][:2]))]  # fmt: skip
        trace = np.stack(self._trace)  # (steps, n, 3)
        walk = self.world.source_path  # a moving source's place at each step, or None
        return tuple(
            top_view(rooms, self.world.source[i, :2], trace[self._began[i]:, i],
                     self.world.mics.offset, source_path=None if walk is None
                     else walk[: int(self.world.steps[i]) + 1, :2])  # fmt: skip
            for i in range(self.num_envs)
        )

    def observe(self) -> np.ndarray:
        """The current observations (n, size), e.g. after a script set the robots'
        episodes with ``world.reset_robots``."""
        return self._observe()

    def _observe(self) -> np.ndarray:
        cfg = self.obs_config
        obs = np.empty((self.num_envs, cfg.size), dtype=np.float32)
        last = self._last if self._last is not None else obs[:0]
        sk.observe_into(self.world.energies, self.world.desired_energy, self._command, last,
                        cfg.include_energies, cfg.include_command, sp.LN_RHO_MAX,
                        sp.ENERGY_RATIO_MAX, sp.ENERGY_MAX, obs)  # fmt: skip
        self._last = obs
        return obs

    def _info(self) -> dict[str, Any]:
        return self.world.truth()
