"""A gated source on the signal engine has not been sounding before the run: until its
onset the microphones hear the room's noise alone, not the reverberant decay of a sound
played before t = 0 (a looped signal filled the room with the end of its own array, so a
robot started by a source that is silent until 1 s heard a loud, decaying sound first and
drove at full speed)."""

import numpy as np

from auralservo.experiments.build import ScenarioBuild
from auralservo.experiments.schema import load_scenario


def _energies(listener, build, times) -> np.ndarray:
    mics, src, facing = build.teach_geometry()
    listener.reset(np.random.default_rng(3))
    return np.array([listener.hear(t, mics, src, facing) for t in times])


def test_a_source_silent_until_its_onset_is_not_heard_before_it():
    sc = load_scenario("intermittent-following").with_overrides(
        engine="signal", duration=3.0, **{"acoustics.max_order": 1,
                                          "source.gate.onset": 1.0, "source.gate.on": 0.0,
                                          "source.gate.off": 0.0})  # fmt: skip
    build = ScenarioBuild(sc)
    times = 0.05 * np.arange(1, 41)
    gated = _energies(build.listener(gated=True), build, times)
    silent = _energies(build.listener(silent=True), build, times)
    before = times < 1.0
    # before the onset: the noise alone (the same noise stream's level, within 1 dB)
    ratio_db = 10 * np.log10(gated[before] / silent[before])
    assert np.abs(ratio_db).max() < 1.0, ratio_db
    # after it, the source: 20 dB SNR at the teaching pose
    after = times > 1.3
    assert 10 * np.log10(gated[after].mean() / silent[after].mean()) > 15.0
    # a source that sounds from the start (no gate) is heard in steady state at once
    steady = _energies(build.listener(), build, times[:5])
    assert 10 * np.log10(steady[0].mean() / steady[-1].mean()) < 1.0
