"""``auralservo compare``: its quick form runs here, and its report has every method and
scenario; methods and scenarios that users register run through the same machinery."""

from __future__ import annotations

import csv
import functools
import math

import pytest

from auralservo.baselines import PipelineSettings
from auralservo.cli import main
from auralservo.experiments.compare import (
    EVAL_SEED,
    SCENARIOS,
    register_scenario,
    run_compare,
    step_costs,
)
from auralservo.experiments.methods import METHODS, localize_then_move, register_method
from auralservo.experiments.sweep import Sweep, SweepError


def test_the_quick_compare_reports_every_method_on_every_scenario(tmp_path):
    assert main(["compare", "--quick", "--workers", "1", "--out", str(tmp_path)]) == 0
    report = (tmp_path / "report.md").read_text()
    for name in SCENARIOS:
        section = report.split(f"## {name}\n", 1)[1].split("\n## ", 1)[0]
        for method in METHODS:
            assert f"\n| {method} |" in section, (name, method)
    with (tmp_path / "episodes.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    expected = sum(len(SCENARIOS[s].factory(True, EVAL_SEED)) for s in SCENARIOS) * len(METHODS)
    assert len(rows) == expected
    assert {r["method"] for r in rows} == set(METHODS)
    assert (tmp_path / "trajectories-room.png").stat().st_size > 0
    assert (tmp_path / "success-vs-rt60.png").stat().st_size > 0
    # the same episodes for every method: the same start poses
    starts = {}
    for r in rows:
        starts.setdefault((r["scenario"], r["index"]), set()).add((r["x0"], r["y0"], r["theta0"]))
    assert all(len(v) == 1 for v in starts.values())
    # the report again from the table: the same tables, but for the CPU column
    again = tmp_path / "again"
    assert main(["compare", "--from", str(tmp_path), "--quick", "--out", str(again)]) == 0

    def tables(text: str) -> list[str]:
        return [line.rsplit("|", 2)[0] for line in text.splitlines() if line.startswith("| ")]

    assert tables((again / "report.md").read_text()) == tables(report)


def test_a_registered_method_and_scenario_run_in_worker_processes():
    register_method("ltm-two-probes", functools.partial(localize_then_move,
                                                        settings=PipelineSettings(max_probes=2)))
    base = SCENARIOS["room"].factory(True, 0)
    register_scenario(
        "tiny",
        lambda quick, seed: Sweep(base.scenario, starts=2, seed=seed, start=base.start),
        "two starts",
    )
    try:
        result = run_compare(["tiny"], ["ltm-two-probes", "ild+energy"], quick=True,
                             workers=2, samples=0)  # fmt: skip
    finally:
        METHODS.pop("ltm-two-probes")
        SCENARIOS.pop("tiny")
    assert len(result.rows) == 4
    assert {r["method"] for r in result.rows} == {"ltm-two-probes", "ild+energy"}


def test_compare_rejects_unknown_names():
    with pytest.raises(SweepError, match="--methods"):
        run_compare(["room"], ["no-such-method"], quick=True)
    with pytest.raises(SweepError, match="--scenarios"):
        run_compare(["no-such-scenario"], quick=True)


def test_step_costs_are_measured_for_every_method():
    costs = step_costs(list(METHODS), blocks=8, repeats=2)
    assert set(costs) == set(METHODS)
    assert all(math.isfinite(c) and c > 0 for c in costs.values())
