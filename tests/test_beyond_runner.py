"""`experiment beyond` runs each part's episodes over worker processes: the results are
those of a run in this process, in the scenarios' order."""

import numpy as np

from auralservo.experiments.beyond import run_all
from auralservo.experiments.schema import load_scenario


def test_episodes_over_two_workers_are_those_run_here_in_order():
    base = load_scenario("freefield").with_overrides(duration=3.0)
    scenarios = [base.with_overrides(seed=s, **{"robot.start": [-1.0 - 0.5 * s, 0.2, 0.1]})
                 for s in range(3)]  # fmt: skip
    here = run_all(scenarios, workers=1)
    there = run_all(scenarios, workers=2)
    assert len(there) == 3
    for a, b in zip(here, there):
        np.testing.assert_array_equal(a.pose, b.pose)
        np.testing.assert_array_equal(a.e_left, b.e_left)
    # distinct episodes, so the order is checked too
    assert len({float(r.pose[-1, 0]) for r in there}) == 3
