"""``activity.aging``: the syllable average over a span of time, so that a loud window
does not lock the drop rule for the rest of a burst that never pauses."""

from __future__ import annotations

import pytest

from auralservo.sensing.activity import ActivityDetector

NOISE = 0.01
#: A source that never pauses: one loud window, then windows 2.5 dB below it and
#: 1 dB below one another in turn (a loudness that varies word by word).
LEVELS = [NOISE] * 5 + [1.0] * 6 + [4.0] + [1.0, 0.8] * 20


def _heard(det: ActivityDetector, levels) -> list[bool]:
    state = det.start()
    return [state.update(det, v, v) for v in levels]


def test_without_aging_one_loud_window_locks_the_rest_of_a_burst_out():
    heard = _heard(ActivityDetector(average=0.25), LEVELS)
    after = heard[LEVELS.index(4.0) + 1:]
    assert all(after[:4])  # while the loud window is not the span's oldest
    assert not any(after[4:])  # then it never leaves the span: every window refused


def test_with_aging_the_loud_window_ages_out_and_the_burst_is_heard_again():
    heard = _heard(ActivityDetector(average=0.25, aging=True), LEVELS)
    loud = LEVELS.index(4.0)
    after = heard[loud + 1:]
    assert all(after[:4]) and not after[4]  # the drop as it leaves: refused, as without
    assert all(after[5:])  # once it has aged out, every window is heard


@pytest.mark.parametrize("aging", [False, True])
def test_a_burst_end_is_refused_either_way(aging):
    """A reverberant tail, falling 3 dB a window: from its third window on it pulls the
    span's mean down by more than drop_db, refused with or without aging."""
    tail = [10 ** (-0.3 * k) for k in range(1, 6)]
    levels = [NOISE] * 5 + [1.0] * 8 + tail
    heard = _heard(ActivityDetector(average=0.25, aging=aging), levels)
    assert all(heard[7:15]) and not any(heard[15:])


def test_aging_changes_nothing_on_a_steady_source():
    levels = [NOISE] * 5 + [1.0, 0.9, 1.1] * 10
    plain = ActivityDetector(average=0.25)
    aged = ActivityDetector(average=0.25, aging=True)
    sp, sa = plain.start(), aged.start()
    for v in levels:
        assert sp.update(plain, v, v) == sa.update(aged, v, v)
        if sp.heard:
            assert sp.mean_recent() == pytest.approx(sa.mean_recent())


def test_aging_must_be_a_boolean():
    with pytest.raises(TypeError, match="aging"):
        ActivityDetector(aging=1)  # type: ignore[arg-type]
