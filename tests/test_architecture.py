"""The package's layers import downwards only, the paper's constants have one home, and a
new feature is one new class, defined outside the package."""

from __future__ import annotations

import ast
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np
import pytest

import auralservo as asv
from auralservo.core.interaction import ild_row
from auralservo.simulation.driver import simulate, teach_servo
from auralservo.simulation.listeners import FreeFieldListener
from auralservo.simulation.trajectories import Static

PACKAGE = Path(asv.__file__).parent

#: What each layer may import from the rest of the package.
ALLOWED = {
    "core": set(),
    "sensing": {"core"},
    "acoustics": {"core", "rng"},
    "simulation": {"core", "sensing", "acoustics", "rng", "loop", "viz"},
    "baselines": {"core"},
    "experiments": {"core", "sensing", "acoustics", "simulation", "baselines", "rng", "loop",
                    "viz"},  # fmt: skip
    "live": {"core", "sensing", "simulation", "loop", "viz"},
    "batched": {"core", "acoustics", "simulation", "experiments"},
    "gym": {"batched", "simulation", "experiments", "rng"},
}


def _package_imports(path: Path, root: Path = PACKAGE) -> set[str]:
    """Top-level subpackages or modules of auralservo that ``path`` imports."""
    tree = ast.parse(path.read_text())
    rel = path.relative_to(root).parts[:-1]  # the file's package, inside auralservo
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = list(rel[: len(rel) - node.level + 1])
                parts = base + (node.module.split(".") if node.module else [])
                names = [parts] if parts else [[a.name] for a in node.names]
            elif node.module and node.module.split(".")[0] == "auralservo":
                names = [node.module.split(".")[1:] or [a.name for a in node.names][:1]]
            else:
                continue
            for parts in names:
                if parts:
                    found.add(parts[0])
        elif isinstance(node, ast.Import):
            for alias in node.names:
                parts = alias.name.split(".")
                if parts[0] == "auralservo" and len(parts) > 1:
                    found.add(parts[1])
    return found


@pytest.mark.parametrize("layer", sorted(ALLOWED))
def test_each_layer_imports_only_the_layers_below_it(layer):
    files = sorted((PACKAGE / layer).rglob("*.py"))
    assert files, f"no modules in {layer}"
    for path in files:
        imported = _package_imports(path) - {layer}
        assert imported <= ALLOWED[layer], (
            f"{path.relative_to(PACKAGE)} imports {sorted(imported - ALLOWED[layer])}"
        )


def test_the_control_core_imports_neither_simulation_nor_acoustics():
    for path in (PACKAGE / "core").rglob("*.py"):
        text = path.read_text()
        assert not re.search(r"\b(simulation|acoustics|experiments|sensing)\b", _imports(text)), (
            path
        )


def _imports(text: str) -> str:
    return "\n".join(
        line for line in text.splitlines() if line.lstrip().startswith(("from", "import"))
    )


def test_the_import_checker_sees_a_forbidden_import(tmp_path):
    # The checker itself can fail: a core module importing the simulator is caught.
    (tmp_path / "core").mkdir()
    bad = tmp_path / "core" / "probe.py"
    bad.write_text("from ..simulation import robot\nfrom .law import Command\n")
    assert _package_imports(bad, root=tmp_path) == {"simulation", "core"}
    bad.write_text("from auralservo.acoustics.rooms import Environment\n")
    assert _package_imports(bad, root=tmp_path) == {"acoustics"}


def test_the_papers_constants_are_written_once():
    # The sampling rate and the window length appear as numbers only in core/paper.py.
    offenders = []
    for path in PACKAGE.rglob("*.py"):
        if path.name == "paper.py":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Constant) and type(node.value) is int:
                if node.value in (48000, 2560):
                    offenders.append(f"{path.relative_to(PACKAGE)}:{node.lineno}: {node.value}")
    assert not offenders, "\n".join(offenders)


def test_the_public_contract_of_the_top_level_package_holds():
    for name in ("MicPair", "Servo", "frame_energies", "StreamingEnergyEstimator", "Task",
                 "ILDFeature", "EnergyFeature", "paper_gain", "VelocityLimits"):  # fmt: skip
        assert hasattr(asv, name), name
    servo = asv.Servo(asv.MicPair())
    for method in ("set_desired", "teach", "command", "step"):
        assert callable(getattr(servo, method))


# -- a feature defined outside the package ------------------------------------------------
@dataclass(frozen=True)
class NormalisedDifference:
    """Z = (E_right - E_left) / (E_right + E_left) = (rho - 1) / (rho + 1), the variable of
    eq. (21). dZ/drho = 2 / (rho + 1)^2, so its row is that factor times L_rho."""

    desired: float | None = 0.5  # the desired value of 1 + Z, kept positive
    name: ClassVar[str] = "z"
    key: ClassVar[str] = "z"

    @property
    def desired_value(self) -> float:
        return self.desired - 1.0

    def value(self, m: asv.Measurement) -> float:
        return (m.e_right - m.e_left) / (m.e_right + m.e_left)

    def error(self, value: float) -> float:
        return value - self.desired_value

    def interaction(self, value: float, x: float, y: float, spacing: float):
        rho = (1.0 + value) / (1.0 - value)
        factor = 2.0 / (rho + 1.0) ** 2
        return tuple(factor * v for v in ild_row(rho, x, y, spacing))

    def degenerate(self, x: float, y: float, spacing: float) -> bool:
        return not (x * x + y * y + 0.25 * spacing**2 - spacing * x) > 0

    def learn(self, m: asv.Measurement) -> float:
        return 1.0 + self.value(m)

    def with_desired(self, desired: float) -> NormalisedDifference:
        return NormalisedDifference(desired)


def test_a_toy_feature_defined_outside_the_package_is_servoed_on():
    mics = asv.MicPair()
    task = asv.Task((NormalisedDifference(1.0),), ("omega",), "toy orientation")
    servo = asv.Servo(mics, task=task)
    assert servo.task.names == ("z",)
    # Louder on the left: Z < 0, the robot turns left (omega > 0); and the other way.
    assert servo.step(left=2.0, right=1.0).command.omega > 0
    assert servo.step(left=1.0, right=2.0).command.omega < 0
    # Closed loop in free field: it turns to face a source 60 degrees to its left.
    src = Static((2.0, 2.0 * math.tan(math.radians(60.0))))
    start = (-mics.offset, 0.0, 0.0)  # the microphone midpoint at the origin, facing +x
    result = simulate(servo, FreeFieldListener(), src, start, duration=20.0, rng=1)
    assert abs(result.final_bearing_deg) < 1.0
    assert result.feature_names == ("z",)
    assert abs(result.error("z")[-1]) < 5e-3


def test_a_toy_feature_stacks_with_the_energy_and_is_taught():
    mics = asv.MicPair()
    task = asv.Task((NormalisedDifference(1.0), asv.EnergyFeature()), ("u", "omega"))
    servo = asv.Servo(mics, task=task)
    teach_servo(servo, FreeFieldListener(), Static((0.0, 0.0)), 0.8)
    assert servo.desired["z"] == pytest.approx(1.0)  # taught facing the source: Z = 0
    result = simulate(servo, FreeFieldListener(), Static((0.0, 0.0)), (2.0, 1.0, math.pi),
                      duration=40.0, desired_distance=0.8, rng=2)  # fmt: skip
    assert result.converged()
    assert np.isfinite(result.features).all()


def test_a_task_refuses_an_object_that_is_not_a_feature():
    with pytest.raises(TypeError, match="Feature protocol"):
        asv.Task(("rho",), ("omega",))
