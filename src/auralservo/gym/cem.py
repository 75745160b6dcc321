"""A small policy for the vector environment and its cross-entropy search (NumPy only).

The policy (:class:`MirrorPolicy`) is linear in a few features of what the robot
measures, squashed into the limits, and mirror-symmetric: swapping left and right
(ln rho -> -ln rho) flips omega and keeps u, as the task and the paper's law do. With
``L = ln rho``, ``G = ln(E / E*)``, ``s = sign(L)`` and a memory ``m`` (below)::

    u     = u_max     tanh(a . (1, G, |L|, m, u_prev / u_max))
    omega = omega_max tanh(b . (L, s, s G, s m, omega_prev / omega_max))

ten numbers. The log-ILD law (eqs. 40-41 with s = ln rho, the fixed estimate) is close to
this family: with x-hat = sign(rho - 1), its u has a |ln rho| and an energy term and its
omega a ln rho and a sign(ln rho) times energy term; the gain and the saturation are what
the linear form leaves out. The memory ``m`` is the energy's trend, an exponential
average of the change of G per step (scaled by :data:`TREND_SCALE`), which the law has
not: a falling energy while driving forward says that the source is behind.

:func:`fit_to_law` fits the policy to the log-ILD law's commands on its own rollouts
(least squares before the squashing): the search starts there. :func:`train` is the
cross-entropy method: each iteration samples a population of parameter vectors around
the mean, runs every candidate on the same training episodes of the vector environment,
scores each by :func:`episode_score` (success-aligned, below), refits the mean and spread
to the elite and keeps the best candidate seen. Every candidate hears the same acoustic
deviates on the same episode (common random numbers), so scores differ by the policy only
and the best candidate, run again, scores the same. Seeded: the same seed gives the same
run.

The score of an episode, at its end (a wall hit or the duration), with e_d the distance
error over its tolerance (10 % of d*) and e_b the bearing error over its tolerance (5
degrees)::

    score = [success] + 0.5 exp(-(e_d + e_b) / 2) [no wall hit] - [wall hit]

so success counts first and the smooth term ranks the near misses; it is the criterion
the comparison reports (:data:`~auralservo.simulation.results.DISTANCE_TOL`,
:data:`~auralservo.simulation.results.BEARING_TOL_DEG`), not the environment's
time-integrated reward, which ranked a policy that stops short of the desired pose
above ones that reach it (the README has the runs).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..batched import BatchedServo, Episode
from ..experiments.build import ScenarioBuild
from ..rng import as_rng
from ..simulation.results import BEARING_TOL_DEG, DISTANCE_TOL
from .vector import AuralServoVectorEnv

__all__ = ["MirrorPolicy", "CEMResult", "episode_score", "fit_to_law", "log_ild_law", "train",
           "rollout", "start_episodes", "N_PARAMS", "TREND_SCALE", "TREND_SMOOTHING"]  # fmt: skip

#: Parameters: five for u, five for omega.
N_PARAMS = 10
#: The energy trend's scale: the change of ln E per step at 0.5 m/s, 2.5 m from the
#: source, in 50 ms steps (2 v dt / r).
TREND_SCALE = 0.02
#: Weight of the newest change in the trend's exponential average.
TREND_SMOOTHING = 0.1
#: G = ln(E / E*) is clipped to this (the observation's ratio reaches 0 and 1e6).
G_MAX = 8.0


class MirrorPolicy:
    """The policy of the module doc, for ``n`` robots with their own memory each.

    ``act(theta, obs)`` takes parameters (10,) for every robot or (n, 10), one row each,
    and observations (n, 4): ln rho, E/E*, and the last command (the vector environment's
    ``include_command``). Call :meth:`reset` at each robot's new episode.
    """

    def __init__(self, n: int, limits: tuple[float, float]) -> None:
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
            raise ValueError(f"n must be an integer >= 1, got {n!r}")
        lim = np.asarray(limits, dtype=np.float64)
        if lim.shape != (2,) or not (np.isfinite(lim).all() and (lim > 0).all()):
            raise ValueError(f"limits must be two finite values > 0, got {limits!r}")
        self.n = int(n)
        self.limits = lim
        self._g = np.full(self.n, np.nan)  # the last G heard
        self._trend = np.zeros(self.n)

    def reset(self, which: np.ndarray | None = None) -> None:
        """Forget the memory of the robots ``which`` (all by default)."""
        idx = slice(None) if which is None else np.asarray(which)
        self._g[idx] = np.nan
        self._trend[idx] = 0.0

    def features(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(even, odd) features (n, 5) each, for u and omega; updates the memory."""
        obs = np.asarray(obs, dtype=np.float64)
        if obs.shape != (self.n, 4):
            raise ValueError(f"obs must have shape ({self.n}, 4) (include_command), "
                             f"got {obs.shape}")  # fmt: skip
        ln_rho = obs[:, 0]
        g = np.clip(np.log(np.maximum(obs[:, 1], 1e-12)), -G_MAX, G_MAX)
        change = np.where(np.isnan(self._g), 0.0, g - self._g)
        self._trend += TREND_SMOOTHING * (change / TREND_SCALE - self._trend)
        self._g = g
        s = np.sign(ln_rho)
        m = self._trend
        one = np.ones(self.n)
        even = np.column_stack([one, g, np.abs(ln_rho), m, obs[:, 2] / self.limits[0]])
        odd = np.column_stack([ln_rho, s, s * g, s * m, obs[:, 3] / self.limits[1]])
        return even, odd

    def squash(self, theta: np.ndarray, even: np.ndarray, odd: np.ndarray) -> np.ndarray:
        """(n, 2) commands for parameters (10,) or (n, 10) and the features."""
        th = np.broadcast_to(np.asarray(theta, dtype=np.float64), (self.n, N_PARAMS))
        z = np.column_stack([np.einsum("ij,ij->i", th[:, :5], even),
                             np.einsum("ij,ij->i", th[:, 5:], odd)])  # fmt: skip
        return np.tanh(z) * self.limits

    def act(self, theta: np.ndarray, obs: np.ndarray) -> np.ndarray:
        """(n, 2) commands (u, omega), finite and within the limits."""
        theta = np.asarray(theta, dtype=np.float64)
        if theta.shape not in ((N_PARAMS,), (self.n, N_PARAMS)) or not np.isfinite(theta).all():
            raise ValueError(f"theta must be finite with shape ({N_PARAMS},) or "
                             f"({self.n}, {N_PARAMS}), got {theta.shape}")  # fmt: skip
        return self.squash(theta, *self.features(obs))


def episode_score(distance: np.ndarray, bearing: np.ndarray, wall: np.ndarray,
                  desired_distance: float) -> np.ndarray:  # fmt: skip
    """The module doc's score per episode, from its final distance (m), bearing (rad)
    and whether it ended at a wall."""
    e_d = np.abs(np.asarray(distance) - desired_distance) / (DISTANCE_TOL * desired_distance)
    e_b = np.degrees(np.abs(np.asarray(bearing))) / BEARING_TOL_DEG
    wall = np.asarray(wall, dtype=bool)
    ok = (~wall) & (e_d <= 1.0) & (e_b <= 1.0)
    return ok + 0.5 * np.exp(-0.5 * (e_d + e_b)) * ~wall - wall


def start_episodes(env: AuralServoVectorEnv, episodes: list[Episode], seed: int,
                   common: int | None = None) -> np.ndarray:  # fmt: skip
    """Reset ``env`` with ``seed`` and start robot ``i`` in ``episodes[i]``, as
    :func:`rollout` starts them (``common``: see there); their first observations. The
    world's ``acoustic_seeds`` and ``desired_energy`` are then each robot's for its
    episode."""
    n = env.num_envs
    if len(episodes) != n:
        raise ValueError(f"episodes: need {n}, got {len(episodes)}")
    env.reset(seed=seed)
    streams = None
    if common is not None:
        if n % common:
            raise ValueError(f"common must divide the number of robots {n}, got {common}")
        # robots i = j (mod k) get robot j's episode stream, as it was at the reset (no
        # episode spawned from it yet)
        first = env.world.streams
        streams = [np.random.SeedSequence(first[i % common].entropy,
                                          spawn_key=first[i % common].spawn_key)
                   for i in range(n)]  # fmt: skip
    env.world.reset_robots(np.arange(n), list(episodes), streams=streams)
    return env.observe()


def rollout(env: AuralServoVectorEnv, controller: Callable[[np.ndarray, np.ndarray], np.ndarray],
            episodes: list[Episode], seed: int, common: int | None = None
            ) -> dict[str, np.ndarray]:  # fmt: skip
    """Run ``controller(obs, alive) -> (n, 2)`` on the vector environment's robots, robot
    ``i`` in ``episodes[i]``, until every episode has ended (``alive`` marks the robots
    still in their episode; what follows an end is not counted). With ``common`` = k,
    robots i and j with i = j (mod k) also share their acoustic stream (common random
    numbers: the same policy on the same episode hears the same). Returns each robot's
    final distance (m), bearing (rad), wall hit, path length (m), return (the sum of
    the environment's rewards, :mod:`.spaces`) and tracking error (the mean of
    |distance - d*| over its episode's steps, m: how well a moving source was followed)."""
    n = env.num_envs
    obs = start_episodes(env, episodes, seed, common)
    alive = np.ones(n, dtype=bool)
    final_d, final_b, path, ret = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n)
    off, count = np.zeros(n), np.zeros(n)
    wall = np.zeros(n, dtype=bool)
    while alive.any():
        cmd = controller(obs, alive)
        before = env.world.pose[:, :2].copy()
        obs, reward, terminated, truncated, info = env.step(cmd)
        ret += np.where(alive, reward, 0.0)
        path += np.where(alive, np.hypot(*(info["pose"][:, :2] - before).T), 0.0)
        new = alive & (terminated | truncated)
        off += np.where(alive, np.abs(info["distance"] - env.desired_distance), 0.0)
        count += alive
        final_d[new] = info["distance"][new]
        final_b[new] = info["bearing"][new]
        wall[new] = terminated[new]
        alive &= ~new
    tracking = np.divide(off, count, out=np.full(n, np.nan), where=count > 0)
    return {"distance": final_d, "bearing": final_b, "wall": wall, "path": path, "return": ret,
            "tracking": tracking}


def log_ild_law(env: AuralServoVectorEnv) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """The log-ILD law (the scenario's servo with s = ln rho) as a ``controller``."""
    sc = env.world.scenario.with_overrides(**{"servo.ild": "log"})
    law = BatchedServo(ScenarioBuild(sc).servo())
    return lambda obs, alive: law.commands(env.world.energies, env.world.desired_energy)


def fit_to_law(env: AuralServoVectorEnv, episodes: list[Episode], seed: int,
               clip: float = 0.95) -> np.ndarray:  # fmt: skip
    """Parameters whose policy best matches the log-ILD law on the law's own rollouts of
    ``episodes``: least squares of atanh(command / limit), clipped to +-``clip``, on the
    policy's features."""
    law = log_ild_law(env)
    policy = MirrorPolicy(env.num_envs, env.limits)
    rows: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []

    def controller(obs, alive):
        even, odd = policy.features(obs)
        cmd = law(obs, alive)
        rows.append((even[alive], odd[alive], cmd[alive]))
        return cmd

    rollout(env, controller, episodes, seed)
    even, odd, cmd = (np.concatenate([r[k] for r in rows]) for k in range(3))
    target = np.arctanh(np.clip(cmd / np.asarray(env.limits), -clip, clip))
    a = np.linalg.lstsq(even, target[:, 0], rcond=None)[0]
    b = np.linalg.lstsq(odd, target[:, 1], rcond=None)[0]
    return np.concatenate([a, b])


@dataclass
class CEMResult:
    """What :func:`train` found: the best parameters, their training score, and per
    iteration the best score so far, the population's best and the elite's mean."""

    theta: np.ndarray
    score: float
    best: list[float] = field(default_factory=list)
    population_best: list[float] = field(default_factory=list)
    elite_mean: list[float] = field(default_factory=list)
    start_score: float = math.nan


def train(
    env: AuralServoVectorEnv,
    episodes: list[Episode],
    *,
    iterations: int,
    population: int,
    seed: int | np.random.SeedSequence | None,
    start: np.ndarray | None = None,
    spread: float = 0.5,
    elite_fraction: float = 0.25,
    smoothing: float = 0.7,
    noise_floor: float = 0.02,
    objective: str = "success",
    log: Callable[[str], None] | None = None,
) -> CEMResult:
    """The cross-entropy method of the module doc on ``env``, which must hold
    ``population * len(episodes)`` robots: candidate k runs on robots k E .. k E + E - 1.

    ``start`` is the first mean (zeros if None) and is candidate 0 of the first
    iteration; from then on candidate 0 is the best seen, so the best score never falls.
    ``objective`` is ``"success"`` (:func:`episode_score`) or ``"return"`` (the
    environment's return, for comparison).
    """
    if objective not in ("success", "return"):
        raise ValueError(f"objective must be 'success' or 'return', got {objective!r}")
    e = len(episodes)
    if iterations < 1 or population < 2 or e < 1:
        raise ValueError("iterations >= 1, population >= 2 and at least one episode needed")
    if env.num_envs != population * e:
        raise ValueError(f"env must have population * episodes = {population * e} robots, "
                         f"has {env.num_envs}")  # fmt: skip
    rng = as_rng(seed)
    world_seed = int(rng.integers(2**31))
    mean = np.zeros(N_PARAMS) if start is None else np.asarray(start, dtype=np.float64).copy()
    std = np.full(N_PARAMS, float(spread))
    n_elite = max(2, int(round(elite_fraction * population)))
    policy = MirrorPolicy(env.num_envs, env.limits)
    result = CEMResult(mean.copy(), -math.inf)
    d_star = env.desired_distance
    for it in range(iterations):
        cand = mean + std * rng.standard_normal((population, N_PARAMS))
        cand[0] = mean if it == 0 else result.theta
        theta = np.repeat(cand, e, axis=0)
        policy.reset()
        run = rollout(env, lambda obs, alive, th=theta: policy.act(th, obs),
                      list(episodes) * population, world_seed, common=e)  # fmt: skip
        if objective == "success":
            score = episode_score(run["distance"], run["bearing"], run["wall"], d_star)
        else:
            score = run["return"]
        score = score.reshape(population, e).mean(axis=1)
        if it == 0:
            result.start_score = float(score[0])
        order = np.argsort(-score, kind="stable")
        if score[order[0]] > result.score:
            result.theta, result.score = cand[order[0]].copy(), float(score[order[0]])
        elite = cand[order[:n_elite]]
        mean = smoothing * elite.mean(axis=0) + (1.0 - smoothing) * mean
        std = smoothing * elite.std(axis=0) + (1.0 - smoothing) * std + noise_floor
        result.best.append(result.score)
        result.population_best.append(float(score[order[0]]))
        result.elite_mean.append(float(score[order[:n_elite]].mean()))
        if log is not None:
            log(f"iteration {it + 1:2d}: population best {score[order[0]]:.3f}, elite mean "
                f"{result.elite_mean[-1]:.3f}, best so far {result.score:.3f}")  # fmt: skip
    return result
