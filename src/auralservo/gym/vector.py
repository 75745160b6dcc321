"""The batched world as a native ``gymnasium.vector.VectorEnv`` (autoreset: next step).

``gymnasium.make_vec("auralservo/AuralServo-v0", num_envs=N,
vectorization_mode="vector_entry_point")`` gives it. Every sub-environment is one robot of
a :class:`~auralservo.batched.world.BatchedWorld`: the same observations and rewards as
:class:`~.env.AuralServoEnv` (:mod:`.spaces`), stepped in one compiled call. A robot whose
episode ended is reset at the next step, whose action it ignores (Gymnasium's
``AutoresetMode.NEXT_STEP``): that step returns its first observation, reward 0 and
neither terminated nor truncated.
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
from . import spaces as sp
from .env import DEFAULT_SCENARIO, _load

__all__ = ["AuralServoVectorEnv"]


class AuralServoVectorEnv(VectorEnv):
    """``num_envs`` robots of one batched world (see the module doc).

    ``mode`` is the batched world's: ``"full"`` (the energy engine's model per pose) or
    ``"fast"`` (the fluctuation's covariance per episode). The other parameters are those
    of :class:`~.env.AuralServoEnv`; the scenario must have one room.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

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
        if render_mode is not None:
            raise ValueError("the vector environment does not render; use AuralServoEnv")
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
        self.render_mode = None
        self.desired_distance = float(sc["teach"]["distance"])
        self.dt = self.world.dt
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self._command = np.zeros((self.num_envs, 2))
        self._last: np.ndarray | None = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if options:
            raise ValueError(f"unknown reset options {sorted(options)}")
        world_seed = int(self.np_random.integers(2**63))
        self.world.reset(world_seed)
        self._autoreset[:] = False
        self._command[:] = 0.0
        self._last = None
        obs = self._observe()
        return obs, self._info()

    def step(self, actions):
        a = np.asarray(actions, dtype=np.float64).reshape(self.num_envs, 2)
        if not np.isfinite(a).all():
            raise ValueError("actions must be finite")
        lim = np.array(self.limits)
        a = np.clip(a, -lim, lim)
        ended = self._autoreset.copy()
        a[ended] = 0.0
        st = self.world.step(a)
        self._command = a
        done = np.flatnonzero(ended)
        if done.size:
            self.world.reset_robots(done)
            self._command[done] = 0.0
        status = st.status.copy()
        status[ended] = 0
        terminated = status == COLLISION
        truncated = status == TIMEOUT
        obs = self._observe()
        info = self._info()
        left = (self.world.limit - self.world.steps) * self.dt
        reward = sp.reward(self.reward_config, info["distance"], info["bearing"], terminated,
                           self.desired_distance, self.dt, left)  # fmt: skip
        reward[ended] = 0.0
        self._autoreset = terminated | truncated
        return obs, reward, terminated, truncated, info

    def _observe(self) -> np.ndarray:
        obs = sp.observe(self.obs_config, self.world.energies, self.world.desired_energy,
                         self._command, self._last)  # fmt: skip
        self._last = obs
        return obs

    def _info(self) -> dict[str, Any]:
        return self.world.truth()
