"""Noise that differs from the teaching (issue: beyond the paper, part 4): E* taught at
30 dB SNR, run at 10 dB in the paper's room; the noise floor learned in silences is
subtracted from both channels at teaching and at run time; or, without a known silence,
found by minimum statistics."""

from __future__ import annotations

import numpy as np
import pytest

from auralservo.experiments.build import run_scenario
from auralservo.experiments.schema import ScenarioError, load_scenario

OTHER_MICS = {"robot.mics.spacing": 0.18, "robot.mics.offset": -0.12}
SEEDS = (1, 2, 3)
PLAIN = {"servo.activity.enabled": False, "servo.activity.subtract": False}


def final_error(**overrides) -> float:
    """|distance - 0.8| at the end (median of the last second), averaged over SEEDS."""
    errors = []
    for seed in SEEDS:
        r = run_scenario(load_scenario("noisy-positioning").with_overrides(seed=seed,
                                                                           **overrides))
        errors.append(float(np.median(np.abs(r.distance[r.t >= r.t[-1] - 1.0] - 0.8))))
    return float(np.mean(errors))


@pytest.mark.parametrize("mics", [{}, OTHER_MICS], ids=["paper-mics", "other-mics"])
def test_compensation_at_10_db_is_within_1_5_times_the_30_db_run(mics):
    at_30 = final_error(**{"acoustics.snr_db": 30.0, **PLAIN, **mics})
    compensated = final_error(**mics)  # the scenario: taught at 30 dB, run at 10 dB
    uncompensated = final_error(**PLAIN, **mics)
    # minimum statistics: no known silence (the run is not told it starts silent)
    minimum = final_error(**{"servo.activity.start_silent": False,
                             "servo.activity.floor": "minimum", **mics})  # fmt: skip
    assert compensated <= 1.5 * at_30
    assert minimum <= 1.5 * at_30
    assert uncompensated > 2.0 * at_30  # without it, E* is reached too far away


def test_without_compensation_the_robot_stops_farther_from_the_source():
    sc = load_scenario("noisy-positioning").with_overrides(**PLAIN)
    r = run_scenario(sc)
    assert r.final_distance > 0.85  # the noise makes up part of E*: reached too far


def test_subtract_needs_the_detector():
    with pytest.raises(ScenarioError, match="servo.activity.subtract"):
        load_scenario("noisy-positioning").with_overrides(**{"servo.activity.enabled": False})
    with pytest.raises(ScenarioError, match="teach.snr_db"):
        load_scenario("noisy-positioning").with_overrides(**{"teach.snr_db": "loud"})
