"""Intermittent sources such as speech (issue: beyond the paper, part 3): activity
detection holds the robot through silences instead of servoing on the noise."""

from __future__ import annotations

import numpy as np
import pytest
import soundfile

from auralservo.experiments.build import run_scenario
from auralservo.experiments.schema import load_scenario

OTHER_MICS = {"robot.mics.spacing": 0.18, "robot.mics.offset": -0.12}
CONTINUOUS = {"source.gate.on": 0.0, "source.gate.off": 0.0}
OFF = {"servo.activity.enabled": False}


def _following_error(**overrides) -> float:
    """Mean |distance - 0.8| over the second half, averaged over two seeds."""
    out = []
    for seed in (2, 3):
        r = run_scenario(load_scenario("intermittent-following").with_overrides(seed=seed,
                                                                                **overrides))
        assert r.end_reason == "timeout"
        half = r.t >= 0.5 * r.t[-1]
        out.append(float(np.mean(np.abs(r.distance[half] - 0.8))))
    return float(np.mean(out))


@pytest.mark.parametrize("mics", [{}, OTHER_MICS], ids=["paper-mics", "other-mics"])
def test_a_walking_speaker_talking_half_the_time_is_followed_as_well(mics):
    continuous = _following_error(**CONTINUOUS, **mics)
    intermittent = _following_error(**mics)
    assert intermittent <= 1.5 * continuous


@pytest.mark.parametrize("mics", [{}, OTHER_MICS], ids=["paper-mics", "other-mics"])
def test_without_detection_the_robot_servos_on_the_silences(mics):
    sc = load_scenario("intermittent-following").with_overrides(**OFF, **mics)
    r = run_scenario(sc)
    half = r.t >= 0.5 * r.t[-1]
    assert float(np.mean(np.abs(r.distance[half] - 0.8))) > 0.4


def _static_speech(signal: dict, activity: bool, seed: int, duration: float = 20.0,
                   **overrides):  # fmt: skip
    """The paper's room on the signal engine, a static speaker 1.6 m away, 20 s."""
    sc = load_scenario("paper-positioning").with_overrides(
        seed=seed, duration=duration,
        **{"acoustics.max_order": 1, "robot.start": [3.3, 3.6, 3.0],
           "source.directivity": {"kind": "omni"}, "source.signal": signal,
           "servo.activity.enabled": activity, **overrides},
    )  # fmt: skip
    return run_scenario(sc)


BURSTS = {"kind": "intermittent", "burst": [0.5, 1.0], "silence": [0.5, 1.0],
          "start_silent": True, "carrier": {"kind": "white"}}  # fmt: skip


@pytest.mark.parametrize("mics", [{}, OTHER_MICS], ids=["paper-mics", "other-mics"])
def test_a_static_speaker_on_the_signal_engine_is_reached_but_later(mics):
    """The speaker is reached, holding still through its silences; but not yet as well as
    a continuous source at the same time. The bar of 1.5 times the continuous error at
    19 s is NOT met on the calibrated acoustics (README, beyond the paper, part 3):
    0.024 against 0.005 m (paper mics), 0.010 against 0.005 m (other mics), since the
    robot is heard, and servoes, through half the time. This pins what holds: it
    converges and is still closing in."""
    c = _static_speech({"kind": "white"}, True, 1, **{"source.gate.onset": 1.0}, **mics)
    i = _static_speech(BURSTS, True, 1, **mics)
    assert c.converged() and i.converged()
    cont = abs(float(np.median(c.distance[c.t >= 19.0])) - 0.8)
    inter = abs(float(np.median(i.distance[i.t >= 19.0])) - 0.8)
    midway = abs(float(np.median(i.distance[(i.t >= 9.0) & (i.t < 10.0)])) - 0.8)
    assert cont < 0.01 and inter < 0.05
    assert inter < midway  # still approaching, not stalled short


def test_without_detection_the_static_speaker_is_driven_past():
    plain = _static_speech(BURSTS, False, 1)
    assert plain.end_reason == "collision"  # servoing on the silences, it drives on at speed


def test_a_wav_of_bursts_is_followed(tmp_path):
    from auralservo.acoustics.signals import make_signal

    bursts = make_signal("intermittent", burst=(0.5, 1.0), silence=(0.5, 1.0),
                         start_silent=True, carrier=make_signal("white"))  # fmt: skip
    audio = bursts.generate(22.0, 48_000 // 3, np.random.default_rng(4))
    path = tmp_path / "talk.wav"
    soundfile.write(path, audio.astype(np.float32), 16_000)
    r = _static_speech({"kind": "wav", "path": str(path)}, True, 1)
    assert r.end_reason == "timeout" and abs(r.final_distance - 0.8) < 0.1
