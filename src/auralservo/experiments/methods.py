"""Control methods that ``auralservo compare`` runs side by side, by name.

A method builds, for a scenario, a controller that :func:`auralservo.loop.drive` closes the
loop with: a :class:`~auralservo.core.servo.Servo` on some task, or any object with
``mics``, ``task.names``, ``teach(left, right, rho)`` and ``step(left, right, itd=...)``
returning a :class:`~auralservo.core.servo.ServoStep` (the localize-then-move baseline).
Register your own with :func:`register_method`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from ..baselines.pipeline import LocalizeThenMove, PipelineSettings
from ..core.law import VelocityLimits
from ..loop import drive
from ..simulation.results import RunResult
from .build import ScenarioBuild, build_servo, mics_of
from .schema import Scenario

__all__ = ["METHODS", "MethodFactory", "register_method", "method_controller", "run_method"]

#: ``factory(scenario) -> controller``.
MethodFactory = Callable[[Scenario], Any]


def _servo(task: str, ild: str = "ratio", probe: bool = False) -> MethodFactory:
    """The servo on ``task``; ``probe`` adds the options beyond the paper that answer a
    source behind: the active front/back probe and clipped saturation."""

    def make(scenario: Scenario) -> Any:
        table = dict(scenario.data)
        servo = {**table["servo"], "task": task, "ild": ild}
        if probe:
            servo["saturation"] = "clip"
            servo["frontback"] = {**servo["frontback"], "enabled": True}
        return build_servo(scenario.with_overrides(servo=servo))

    extra = ", front/back probe and clipped saturation" if probe else ""
    make.__doc__ = f"the aural servo on task {task!r} with the {ild} ILD{extra}"
    return make


def localize_then_move(scenario: Scenario, settings: PipelineSettings | None = None) -> Any:
    """The localize-then-move baseline with the scenario's limits and desired distance."""
    s = scenario["servo"]
    return LocalizeThenMove(mics_of(scenario), scenario["dt"], scenario["teach"]["distance"],
                            VelocityLimits(s["linear_limit"], s["angular_limit"]),
                            settings)  # fmt: skip


#: The methods by name; each builds its controller from a scenario.
METHODS: dict[str, MethodFactory] = {
    "ild+energy": _servo("ild+energy"),
    "log-ild+energy": _servo("ild+energy", "log"),
    "itd+energy": _servo("itd+energy"),
    "log-ild+itd+energy": _servo("ild+itd+energy", "log"),
    "log-ild+energy+probe": _servo("ild+energy", "log", probe=True),
    "localize-then-move": localize_then_move,
}


def register_method(name: str, factory: MethodFactory) -> None:
    """Add (or replace) a method: ``factory(scenario)`` returns a controller."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"method name must be a non-empty string, got {name!r}")
    if not callable(factory):
        raise TypeError(f"method factory must be callable, got {factory!r}")
    METHODS[name] = factory


def method_controller(name: str, scenario: Scenario) -> Any:
    try:
        factory = METHODS[name]
    except KeyError:
        raise ValueError(f"unknown method {name!r}; choose from {sorted(METHODS)}") from None
    return factory(scenario)


def run_method(name: str, scenario: Scenario, factory: MethodFactory | None = None) -> RunResult:
    """Teach method ``name``'s controller (built by ``factory``, by default the registered
    one) and drive it through the scenario's world, as :meth:`ScenarioBuild.run` does for
    the scenario's own servo (same seeds, same world)."""
    build = ScenarioBuild(scenario)
    build.check()
    controller = factory(scenario) if factory is not None else method_controller(name, scenario)
    teach_seed, run_seed = np.random.SeedSequence(scenario["seed"]).spawn(2)
    if scenario["engine"] == "signal":
        teacher = build.listener(duration=scenario["teach"]["windows"] * scenario["dt"] + 1.0)
        listener = build.listener()
    else:
        teacher = listener = build.listener()
    build.teach(controller, teacher, np.random.default_rng(teach_seed))
    return drive(controller, build.world(listener), seed=np.random.default_rng(run_seed),
                 desired_distance=scenario["teach"]["distance"],
                 metadata={**build.metadata(), "method": name})  # fmt: skip
