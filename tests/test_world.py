"""The steppable world: reset and step from outside, the same seed gives the same episode, a
wall hit terminates, the duration truncates; the driver and the results built on it."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest

import auralservo as asv
from auralservo.experiments.build import ScenarioBuild, build_world, run_scenario
from auralservo.experiments.schema import load_scenario
from auralservo.loop import Observation, Transition, drive
from auralservo.simulation.driver import simulate, teach_servo
from auralservo.simulation.listeners import FreeFieldListener
from auralservo.simulation.results import BEARING_TOL_DEG, DISTANCE_TOL, RunList, csv_columns
from auralservo.simulation.trajectories import Static
from auralservo.simulation.world import SimulatedWorld


def free_world(duration: float = 2.0, dof: float | None = 50.0, inside=None) -> SimulatedWorld:
    return SimulatedWorld(FreeFieldListener(dof=dof), Static((0.0, 0.0)), (2.0, 1.0, math.pi),
                          asv.MicPair(), duration=duration, dt=0.05, inside=inside)  # fmt: skip


def rollout(world: SimulatedWorld, seed: int, command=(0.2, 0.3)) -> list[Observation]:
    out = [world.reset(seed)]
    while True:
        tr = world.step(command)
        out.append(tr.observation)
        if tr.terminated or tr.truncated:
            return out


def test_reset_gives_the_first_observation_with_its_ground_truth():
    world = free_world()
    obs = world.reset(seed=1)
    assert obs.t == 0.0 and obs.left > 0 and obs.right > 0
    np.testing.assert_array_equal(obs.truth.pose, [2.0, 1.0, math.pi])
    np.testing.assert_array_equal(obs.truth.source, [0.0, 0.0])


def test_the_same_seed_gives_the_same_episode_twice():
    a, b = rollout(free_world(), seed=7), rollout(free_world(), seed=7)
    c = rollout(free_world(), seed=8)
    assert [(o.t, o.left, o.right) for o in a] == [(o.t, o.left, o.right) for o in b]
    assert [o.left for o in a] != [o.left for o in c]
    # and one world reset twice replays itself
    world = free_world()
    assert [o.left for o in rollout(world, 3)] == [o.left for o in rollout(world, 3)]


def test_the_duration_truncates():
    world = free_world(duration=1.0)
    world.reset(0)
    transitions = [world.step((0.0, 0.0)) for _ in range(world.steps)]
    assert world.steps == 20
    assert not any(tr.truncated for tr in transitions[:-1])
    assert transitions[-1].truncated and transitions[-1].reason == "timeout"
    assert not transitions[-1].terminated and transitions[-1].observation.t == pytest.approx(1.0)


def test_a_wall_hit_terminates():
    # The robot faces -x and drives at 0.5 m/s towards a wall at x = 1.01.
    world = free_world(duration=30.0, inside=lambda pose: pose[0] > 1.01)
    world.reset(0)
    for k in range(1000):  # noqa: B007
        tr = world.step((0.5, 0.0))
        if tr.terminated:
            break
    assert tr.terminated and not tr.truncated and tr.reason == "collision"
    assert tr.observation.truth.pose[0] <= 1.01
    assert math.isnan(tr.observation.left)  # a pose in a wall is not heard
    assert k + 1 == math.ceil((2.0 - 1.01) / (0.5 * 0.05))


def test_step_before_reset_and_non_finite_commands_are_errors():
    world = free_world()
    with pytest.raises(RuntimeError, match="reset"):
        world.step((0.0, 0.0))
    world.reset(0)
    with pytest.raises(ValueError, match="finite"):
        world.step((math.nan, 0.0))


def test_simulate_is_the_driver_over_the_world():
    servo = asv.Servo(asv.MicPair())
    teach_servo(servo, FreeFieldListener(), Static((0.0, 0.0)), 0.8)
    a = simulate(servo, FreeFieldListener(dof=50.0), Static((0.0, 0.0)), (2.0, 1.0, math.pi),
                 duration=10.0, desired_distance=0.8, rng=4)  # fmt: skip
    b = drive(servo, free_world(duration=10.0), seed=4, desired_distance=0.8)
    np.testing.assert_array_equal(a.e_left, b.e_left)
    np.testing.assert_array_equal(a.u, b.u)
    assert len(a) == 200 and a.end_reason == "timeout"


def test_the_driver_stops_at_max_steps_for_worlds_without_an_end():
    servo = asv.Servo(asv.MicPair())
    servo.set_desired(rho=1.0, energy=1.0)
    r = drive(servo, free_world(duration=100.0), seed=0, max_steps=7)
    assert len(r) == 7 and r.end_reason == "max_steps"


def test_a_run_keeps_every_steps_diagnostics(tmp_path):
    servo = asv.Servo(asv.MicPair())
    teach_servo(servo, FreeFieldListener(), Static((0.0, 0.0)), 0.8)
    seen = []
    r = drive(servo, free_world(duration=3.0), seed=1, desired_distance=0.8,
              on_step=lambda obs, step: seen.append(step))  # fmt: skip
    assert r.feature_names == ("rho", "energy")
    np.testing.assert_array_equal(r.features, [s.features for s in seen])
    np.testing.assert_array_equal(r.errors, [s.error for s in seen])
    np.testing.assert_array_equal(r.gain, [s.gain for s in seen])
    np.testing.assert_array_equal(r.determinant, [s.determinant for s in seen])
    np.testing.assert_array_equal(r.estimate, [tuple(s.estimate) for s in seen])
    assert r.status == tuple(s.status.value for s in seen)
    np.testing.assert_allclose(r.feature("rho"), r.rho)
    np.testing.assert_allclose(r.error("energy"), r.energy / servo.desired["energy"] - 1)
    with pytest.raises(KeyError, match="log_rho"):
        r.feature("log_rho")
    path = r.to_csv(tmp_path / "run.csv")
    rows = list(csv.reader(path.open()))
    assert tuple(rows[0]) == csv_columns(("rho", "energy"))
    i = rows[0].index("det_j")
    assert [float(row[i]) for row in rows[1:]] == list(r.determinant)
    assert {row[rows[0].index("status")] for row in rows[1:]} <= {"ok", "saturated"}
    fig = r.plot("diagnostics")
    assert len(fig.axes) == 4


def test_stopped_steps_have_nan_diagnostics():
    servo = asv.Servo(asv.MicPair())
    servo.set_desired(rho=1.0, energy=1.0)
    silent = SimulatedWorld(FreeFieldListener(power=1e-300), Static((0.0, 0.0)),
                            (2.0, 1.0, math.pi), asv.MicPair(), duration=0.5)  # fmt: skip
    servo = asv.Servo(asv.MicPair(), min_energy=1e-200)
    servo.set_desired(rho=1.0, energy=1.0)
    r = drive(servo, silent, seed=0)
    assert set(r.status) == {"no_signal"}
    assert np.isnan(r.features).all() and np.isnan(r.gain).all()


def test_outcomes_are_first_class():
    sc = load_scenario("paper-positioning").with_overrides(engine="energy", duration=25.0)
    r = run_scenario(sc)
    out = r.outcome
    assert out.kind == "converged" and out.success and 0 < out.time < 25.0
    assert r.summary()["outcome"] == "converged"
    # It stays converged from the settling time on, by the one success metric.
    after = r.t >= out.time
    assert np.all(np.abs(r.bearing_deg[after]) <= BEARING_TOL_DEG)
    assert np.all(np.abs(r.distance[after] - 0.8) <= DISTANCE_TOL * 0.8)
    assert not r.failed_conditions() and r.summary()["failed"] == ""
    short = run_scenario(sc.with_overrides(duration=2.0))
    assert short.outcome.kind == "timeout" and short.outcome.time == pytest.approx(2.0)


def test_a_collision_is_an_outcome_with_its_time():
    # The source behind the robot in the paper's room: the detour ends against a wall.
    sc = load_scenario("paper-positioning").with_overrides(
        engine="energy", duration=60.0, **{"robot.start": [5.0, 3.0, 0.0]}
    )
    r = run_scenario(sc)
    assert r.outcome.kind == "collision"
    assert r.outcome.time == pytest.approx(r.metadata["collision_time"])
    assert r.outcome.time == pytest.approx(r.t[-1] + sc["dt"])


def test_a_run_list_summarises_many_runs(tmp_path):
    base = load_scenario("paper-positioning").with_overrides(engine="energy", duration=25.0)
    starts = [[2.0, 3.0, 0.0], [5.0, 3.0, 0.0], [3.0, 1.5, 1.0]]
    runs = RunList([run_scenario(base.with_overrides(**{"robot.start": s})) for s in starts],
                   labels=["ahead", "behind", "side"])  # fmt: skip
    table = runs.summary()
    assert [row["label"] for row in table] == ["ahead", "behind", "side"]
    counts = runs.outcome_counts()
    assert sum(counts.values()) == 3 and counts["collision"] >= 1
    assert runs.success_rate() == pytest.approx(counts["converged"] / 3)
    path = runs.to_csv(tmp_path / "runs.csv")
    rows = list(csv.DictReader(path.open()))
    assert [r["outcome"] for r in rows] == [run.outcome.kind for run in runs]
    assert runs.plot() is not None
    assert len(runs[:2]) == 2 and runs[1] is runs._runs[1]


def test_a_run_builds_its_environment_once(monkeypatch):
    import auralservo.acoustics.rooms as rooms

    calls = []
    original = rooms.Environment.__init__

    def counting(self, *args, **kwargs):
        calls.append(1)
        original(self, *args, **kwargs)

    monkeypatch.setattr(rooms.Environment, "__init__", counting)
    for engine in ("energy", "signal"):
        calls.clear()
        run_scenario(load_scenario("paper-navigation").with_overrides(engine=engine,
                                                                       duration=0.5))  # fmt: skip
        assert len(calls) == 1, engine


def test_a_scenario_world_is_reset_and_stepped_from_outside():
    sc = load_scenario("paper-positioning").with_overrides(engine="energy", duration=1.0)
    build = ScenarioBuild(sc)
    servo = build.servo()
    build.teach(servo, build.listener(), np.random.default_rng(0))
    world = build_world(sc)
    obs = world.reset(5)
    steps = 0
    while True:
        tr: Transition = world.step(servo.command(left=obs.left, right=obs.right))
        steps += 1
        if tr.terminated or tr.truncated:
            break
        obs = tr.observation
    assert steps == 20 and tr.truncated


class DeafWorld:
    """A world that hears nothing on some steps (NaN), as a device that drops out."""

    dt = 0.05

    def __init__(self, deaf_steps: set[int], n: int = 10) -> None:
        self.deaf, self.n, self.k = deaf_steps, n, 0

    def _obs(self) -> Observation:
        nan = float("nan")
        heard = (nan, nan) if self.k in self.deaf else (1.0, 1.2)
        return Observation(self.k * self.dt, *heard)

    def reset(self, seed=None) -> Observation:
        self.k = 0
        return self._obs()

    def step(self, command) -> Transition:
        self.k += 1
        return Transition(self._obs(), truncated=self.k >= self.n)


def test_the_driver_never_passes_an_unheard_window_to_the_servo():
    servo = asv.Servo(asv.MicPair())
    servo.set_desired(rho=1.0, energy=1.0)
    r = drive(servo, DeafWorld({2, 3}), seed=0)
    assert r.status[2] == r.status[3] == "no_signal"
    assert r.u[2] == r.omega[2] == 0.0 and r.status[4] != "no_signal"
    assert not r.has_truth and r.converged() == r.features_converged()


def test_keep_last_bounds_what_a_long_run_keeps():
    servo = asv.Servo(asv.MicPair())
    servo.set_desired(rho=1.0, energy=1.0)
    seen = []
    r = drive(servo, DeafWorld(set(), n=50), seed=0, keep_last=5,
              on_step=lambda obs, step: seen.append(obs.t))  # fmt: skip
    assert len(seen) == 50 and len(r) == 5
    np.testing.assert_allclose(r.t, seen[-5:])
    with pytest.raises(ValueError, match="keep_last"):
        drive(servo, DeafWorld(set()), keep_last=0)
