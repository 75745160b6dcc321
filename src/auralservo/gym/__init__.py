"""Gymnasium environments of the aural servo task.

Importing this package registers ``auralservo/AuralServo-v0`` with ``gymnasium.register``:
``gymnasium.make("auralservo/AuralServo-v0", scenario=..., ranges=...)`` gives the
single-robot :class:`AuralServoEnv`; ``gymnasium.make_vec(..., num_envs=N,
vectorization_mode="vector_entry_point")`` the batched :class:`AuralServoVectorEnv`.
"""

from __future__ import annotations

import gymnasium

from .env import AuralServoEnv
from .spaces import ObservationConfig, RewardConfig
from .vector import AuralServoVectorEnv

__all__ = ["AuralServoEnv", "AuralServoVectorEnv", "ObservationConfig", "RewardConfig", "ENV_ID"]

ENV_ID = "auralservo/AuralServo-v0"

if ENV_ID not in gymnasium.registry:
    gymnasium.register(
        id=ENV_ID,
        entry_point="auralservo.gym.env:AuralServoEnv",
        vector_entry_point="auralservo.gym.vector:AuralServoVectorEnv",
        disable_env_checker=False,
    )
