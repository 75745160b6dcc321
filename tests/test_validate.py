"""``auralservo validate --quick``: the simulator's fidelity bars, against pyroomacoustics."""

from __future__ import annotations

import numpy as np
import pytest

from auralservo.acoustics.decay import t30
from auralservo.acoustics.rir import RIRModel
from auralservo.acoustics.rooms import ShoeboxRoom
from auralservo.cli import main
from auralservo.experiments.validate import ZONES, bars, format_report, validate


@pytest.fixture(scope="module")
def quick_report():
    return validate(quick=True)


def test_quick_validation_meets_every_bar(quick_report):
    """Motion bias (0.5 m/s, 1 rad/s), T30 of the simulated and ground-truth RIRs, the
    energy engine against the signal engine at equal heights and near walls, and the late
    level: both engines' slope of level against distance within 1.5 dB/decade of the
    ground truth's and their mean level within 0.5 dB."""
    checks = bars(quick_report)
    assert len(checks) == 4 + 8 * len(quick_report.zones)
    failed = [(name, figure) for name, ok, figure in checks if not ok]
    assert not failed, failed


def test_quick_validation_covers_equal_heights_and_walls(quick_report):
    zone = quick_report.zones[0]
    assert zone.energy_vs_signal_equal.level  # some poses at equal heights
    assert len(zone.energy_vs_signal_equal.level) < len(zone.energy_vs_signal.level)
    # both engines within a few tenths of a dB of the ground truth
    for diffs in (zone.signal_vs_truth, zone.energy_vs_truth):
        s = diffs.stats()
        assert abs(s["level_mean"]) < 0.5 and s["ild_max"] < 1.0, s
    text = format_report(quick_report)
    assert "ground truth" in text and "approach 0.5 m/s" in text


@pytest.mark.parametrize("zone", ZONES, ids=lambda z: z.name)
def test_simulated_rir_decays_at_the_target_rt60(zone):
    """Every zone of the issue, corridor included: T30 within 5 % at both microphones."""
    room = ShoeboxRoom(zone.size, rt60=zone.rt60)
    model = RIRModel(room, rng=0)
    src = np.array([1.5, 0.9, 0.4]) if zone.size[1] < 2 else np.array([1.5, 2.0, 1.2])
    mic = np.array([6.0, 1.1, 0.4]) if zone.size[1] < 2 else np.array([5.0, 4.0, 0.4])
    h = model.rirs(src, 0.0, np.array([mic, mic + [0.0, 0.3, 0.0]]))
    for k in range(2):
        assert t30(h[k], 48000) == pytest.approx(zone.rt60, rel=0.05)


def test_validate_command_rejects_bad_poses(capsys):
    assert main(["validate", "--poses", "0"]) == 2
    assert "--poses" in capsys.readouterr().out
