"""Intermittent sources such as speech (issue: beyond the paper, part 3): activity
detection holds the robot through silences instead of servoing on the noise."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import soundfile

from auralservo.experiments.build import ScenarioBuild, run_scenario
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
def test_predicting_through_silences_follows_without_the_feed_forward(mics):
    """Without the feed-forward, the prediction from the robot's own motion keeps the law
    acting through the silences: within 1.5 times the continuous source's error under the
    same law (seed 2; holding still instead: 0.66 m against 0.19 m, README)."""
    plain = {"servo.feedforward.enabled": False, **mics}
    runs = [run_scenario(load_scenario("intermittent-following").with_overrides(seed=2, **o))
            for o in ({**CONTINUOUS, **plain}, {"servo.activity.silence": "predict", **plain})]
    cont, pred = (float(np.mean(np.abs(r.distance[r.t >= 30.0] - 0.8))) for r in runs)
    assert pred <= 1.5 * cont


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


def _final_error(r) -> float:
    return abs(float(np.median(r.distance[r.t >= r.t[-1] - 1.0])) - 0.8)


@pytest.mark.parametrize("mics", [{}, OTHER_MICS], ids=["paper-mics", "other-mics"])
def test_a_static_speaker_is_reached_as_well_when_its_silences_are_predicted(mics):
    """Through each silence the law acts on the features predicted from the robot's own
    motion (activity.silence = "predict"), instead of holding still: the speaker talking
    half the time is reached within 1.5 times the continuous source's final error. Seed 1
    here; over seeds 1-2 (README, beyond the paper) 0.006 against 0.011 m (paper mics),
    0.003 against 0.004 m (other mics); holding still, 0.028 and 0.013 m."""
    c = _static_speech({"kind": "white"}, True, 1, **{"source.gate.onset": 1.0}, **mics)
    p = _static_speech(BURSTS, True, 1, **{"servo.activity.silence": "predict"}, **mics)
    assert c.converged() and p.converged()
    assert _final_error(p) <= 1.5 * _final_error(c)
    assert np.mean(np.array(p.status) == "inactive") > 0.3  # half the time is silence


#: Bursts of speech-shaped noise: the default carrier, with its 4 Hz syllables.
SPEECH_BURSTS = {"kind": "intermittent", "burst": [0.5, 1.0], "silence": [0.5, 1.0],
                 "start_silent": True}  # fmt: skip
#: One period of the syllables averaged out, and the silences predicted through.
SPEECH_FIX = {"servo.activity.average": 0.25, "servo.activity.silence": "predict"}


@pytest.mark.parametrize("mics", [{}, OTHER_MICS], ids=["paper-mics", "other-mics"])
def test_speech_shaped_bursts_are_reached_with_the_syllable_average(mics):
    """With the energies averaged over a syllable's period (a burst's reverberant tail
    left out) and the silences predicted through, speech-shaped bursts are reached
    within 1.5 times the final error of the continuous speech-shaped source (averaged
    alike). 16 s here (the experiment: 20 s, seeds 1-2). Against continuous white noise
    the other pair does not meet it (README)."""
    c = _static_speech({"kind": "speech_shaped"}, True, 1, 16.0,
                       **{"source.gate.onset": 1.0, "servo.activity.average": 0.25}, **mics)
    b = _static_speech(SPEECH_BURSTS, True, 1, 16.0, **SPEECH_FIX, **mics)
    assert c.end_reason == b.end_reason == "timeout"
    assert _final_error(b) <= 1.5 * _final_error(c) and _final_error(b) < 0.03


def test_without_the_average_speech_bursts_are_held_short():
    """Window by window, the 1 dB straddle rule drops most of the syllables' falling
    halves and the rest pull the robot about: 0.32 m off after 20 s (seeds 1-2, README)."""
    r = _static_speech(SPEECH_BURSTS, True, 1, 16.0)
    assert _final_error(r) > 0.1


def test_without_detection_the_static_speaker_is_driven_past():
    plain = _static_speech(BURSTS, False, 1)
    assert plain.end_reason == "collision"  # servoing on the silences, it drives on at speed


VOWELS = ((730, 1090, 2440), (270, 2290, 3010), (530, 1840, 2480), (570, 840, 2410),
          (300, 870, 2240), (660, 1720, 2410))  # (F1, F2, F3) of /a i e o u ae/, Hz


def synth_speech(duration: float, fs: int, rng: np.random.Generator,
                 pauses: bool = True) -> np.ndarray:  # fmt: skip
    """A small synthetic speech recording: words of 2-4 syllables (0.12-0.3 s each: a
    fricative onset, then a vowel from a glottal pulse train at 95-145 Hz through three
    formant resonators), separated by pauses of 0.15-0.8 s; syllables at 3-6 Hz. Without
    ``pauses`` the words follow one another (the same speech, continuous)."""
    from scipy.signal import butter, lfilter

    n = int(round(duration * fs))
    out = np.zeros(n)
    pos = int(rng.uniform(0.2, 0.5) * fs)
    b_hp, a_hp = butter(2, 3000 / (fs / 2), "high")
    while pos < n:
        for _ in range(int(rng.integers(2, 5))):
            length = int(rng.uniform(0.12, 0.3) * fs)
            if pos + length >= n:
                break
            t = np.arange(length) / fs
            f0 = rng.uniform(95, 145) * (1 + 0.05 * np.sin(2 * np.pi * 3 * t))
            voiced = np.diff(np.floor(np.cumsum(f0 / fs)), prepend=0.0)
            voiced = voiced + 0.02 * rng.standard_normal(length)
            for formant, bw in zip(VOWELS[int(rng.integers(len(VOWELS)))], (80, 100, 120)):
                r = np.exp(-np.pi * bw / fs)
                voiced = lfilter([1 - r], [1, -2 * r * np.cos(2 * np.pi * formant / fs), r * r],
                                 voiced)  # fmt: skip
            seg = voiced * np.hanning(length)
            seg /= np.std(seg) + 1e-12
            fric = int(rng.uniform(0.02, 0.06) * fs)
            seg[:fric] += 0.3 * lfilter(b_hp, a_hp, rng.standard_normal(fric)) * np.hanning(fric)
            out[pos:pos + length] += seg
            pos += length
        gap = int(rng.uniform(0.15, 0.8) * fs)
        pos += gap if pauses else (n if pos + int(0.3 * fs) >= n else 0)
    return out / np.sqrt(np.mean(out[out != 0] ** 2))


def test_the_synthetic_speech_is_voiced_but_not_a_few_tones():
    """Its long-term spectrum (Welch): most energy between 250 Hz and 2 kHz as in real
    speech, 19 % above 1 kHz, but its 4 kHz octave 19.8 dB below the 500 Hz one and 0.45 %
    of the energy above 3 kHz: poorer in high frequencies than real speech (README)."""
    from scipy.signal import welch

    x = synth_speech(24.0, 16_000, np.random.default_rng(4), True)
    f, p = welch(x[x != 0], 16_000, nperseg=2048)

    def octave(fc: float) -> float:
        return 10 * np.log10(np.sum(p[(f >= fc / 2**0.5) & (f < fc * 2**0.5)]))

    assert max(octave(500) - octave(fc) for fc in (250, 1000, 2000)) < 5.0
    assert 0.15 < np.sum(p[f > 1000]) / np.sum(p) < 0.25
    assert 15.0 < octave(500) - octave(4000) < 25.0
    assert np.sum(p[f > 3000]) / np.sum(p) < 0.01


def _speech_wav(tmp_path, pauses: bool) -> str:
    audio = synth_speech(24.0, 16_000, np.random.default_rng(4), pauses)
    path = tmp_path / ("speech.wav" if pauses else "speech-continuous.wav")
    soundfile.write(path, (0.5 * audio / np.max(np.abs(audio))).astype(np.float32), 16_000)
    return str(path)


#: For speech read from a WAV: the syllable average over a span of time (a loud window no
#: longer locks the drop rule) and the bearing from the ITD (GCC-PHAT), on top of SPEECH_FIX.
WAV_FIX = {**SPEECH_FIX, "servo.activity.aging": True, "servo.task": "itd+energy"}
SEEDS = (1, 2, 3, 4)


def _wav_run(tmp_path, pauses: bool, seed: int, options: dict, mics: dict):
    onset = {} if pauses else {"source.gate.onset": 1.0}
    return _static_speech({"kind": "wav", "path": _speech_wav(tmp_path, pauses)}, True, seed,
                          **onset, **options, **mics)  # fmt: skip


@pytest.mark.parametrize("mics", [{}, OTHER_MICS], ids=["paper-mics", "other-mics"])
def test_continuous_speech_is_read_at_its_loudest_without_aging(tmp_path, mics):
    """The synthetic speech with its pauses removed (about 97 % of the windows hold
    speech): the syllable average over the last heard windows lets one loud window refuse
    every quieter one until the burst ends, and a burst that never pauses never ends; the
    energy read is the loudest windows', the robot stops far (seed 1: 0.43 m off on the
    paper's pair, 0.80 m on the other). Aged over time: 0.039 and 0.034 m (the test
    below, seed 1)."""
    latched = _wav_run(tmp_path, False, 1, {**WAV_FIX, "servo.activity.aging": False}, mics)
    assert _final_error(latched) > 0.2


@pytest.mark.parametrize("mics", [{}, OTHER_MICS], ids=["paper-mics", "other-mics"])
def test_a_wav_of_synthetic_speech_is_reached_as_well_as_the_same_speech_continuous(
        tmp_path, mics):  # fmt: skip
    """Speech written to a WAV (voiced syllables, fricatives, pauses between words; about
    60 % of the windows hold speech), read by the signal engine through soundfile, from
    1.63 m, with WAV_FIX: over seeds 1-4 its final distance error is within 1.5 times that
    of the same speech with its pauses removed (0.034 against 0.045 m on the paper's pair,
    0.032 against 0.032 m on the other; README). Continuous white noise under the same
    options ends 0.006-0.007 m off: against it the bar is not met."""
    talking = [_wav_run(tmp_path, True, seed, WAV_FIX, mics) for seed in SEEDS]
    continuous = [_wav_run(tmp_path, False, seed, WAV_FIX, mics) for seed in SEEDS]
    assert all(r.end_reason == "timeout" for r in talking + continuous)
    assert all(np.mean(np.array(r.status) == "inactive") > 0.2 for r in talking)  # pauses
    mean_talking = np.mean([_final_error(r) for r in talking])
    mean_continuous = np.mean([_final_error(r) for r in continuous])
    assert mean_talking <= 1.5 * mean_continuous and mean_talking < 0.05


def test_with_the_ild_the_other_pair_turns_away_from_speech(tmp_path):
    """The ILD of voiced speech in the room: at the teaching pose its 0.25 s average
    varies by 0.83 dB (sd; white noise 0.05 dB, the test below), and on the other pair
    (0.18 m) 10 degrees move it by about 0.2 dB: with the aged average but the ILD, seed 2 ends
    against a wall (seeds 1, 3 and 4 end 0.025, 0.037 and 0.059 m off)."""
    r = _wav_run(tmp_path, False, 2, {**WAV_FIX, "servo.task": "ild+energy"}, OTHER_MICS)
    assert r.end_reason == "collision"


def _heard_at_a_fixed_pose(signal: dict, band: dict, silent: bool = False,
                           windows: int = 160) -> np.ndarray:  # fmt: skip
    """Window energies (n, 2) heard at the teaching pose (0.8 m on axis) of the room of
    _static_speech, the source static, the sensing band ``band``."""
    sc = load_scenario("paper-positioning").with_overrides(
        seed=1, duration=12.0,
        **{"acoustics.max_order": 1, "source.directivity": {"kind": "omni"},
           "source.signal": signal, **band},
    )  # fmt: skip
    build = ScenarioBuild(sc)
    listener = build.listener(silent=silent)
    listener.reset(np.random.default_rng(1))
    mics_xyz, src, facing = build.teach_geometry()
    return np.array([listener.hear(0.0, mics_xyz, src, facing) for _ in range(windows)])[10:]


def _band_figures(signal: dict, band: dict) -> tuple[float, float]:
    """(sd of the 0.25 s-averaged ILD over the windows holding the source, dB; SNR, dB)."""
    e = _heard_at_a_fixed_pose(signal, band)
    noise = float(np.mean(_heard_at_a_fixed_pose(signal, band, silent=True, windows=40)))
    level = e.mean(axis=1)
    held = level > 0.1 * np.median(level)  # the windows holding speech, not its gaps
    boxes = [e[k - 5:k].sum(axis=0) for k in range(5, len(e)) if held[k - 5:k].all()]
    ild = 10 * np.log10([b[0] / b[1] for b in boxes])
    snr = 10 * np.log10(float(np.mean(level[held])) / noise - 1.0)
    return float(np.std(ild)), float(snr)


def test_a_highpassed_band_steadies_the_ild_of_speech_at_a_cost_in_snr(tmp_path):
    """Why the sensing band (``sensing.highpass``, ``sensing.preemphasis``) stays off. At
    the teaching pose the 0.25 s-averaged ILD of the speech varies by 0.83 dB (sd; white
    noise 0.05 dB); high-passed at 1 kHz, by 0.52 dB, but the speech's energy above 1 kHz
    is a fifth of it and the room's noise is white: the SNR falls from 19.2 to 14.2 dB.
    Pre-emphasis at 48 kHz lifts the noise above the speech's 8 kHz band: the SNR falls to
    -0.7 dB, and the steadier ILD it shows (0.23 dB) is the noise's (README)."""
    speech = {"kind": "wav", "path": _speech_wav(tmp_path, False)}
    full_sd, full_snr = _band_figures(speech, {})
    hp_sd, hp_snr = _band_figures(speech, {"sensing.highpass": 1000.0})
    pre_sd, pre_snr = _band_figures(speech, {"sensing.preemphasis": 0.97})
    white_sd, _ = _band_figures({"kind": "white"}, {})
    assert full_sd > 8 * white_sd
    assert hp_sd < 0.8 * full_sd and hp_snr < full_snr - 3.0
    assert pre_snr < 3.0


#: The options the README's WAV-speech table compares (each on top of activity, seed by seed).
WAV_TABLE = {
    "average + predict": SPEECH_FIX,
    "+ aging": {**SPEECH_FIX, "servo.activity.aging": True},
    "+ itd": {**SPEECH_FIX, "servo.task": "itd+energy"},
    "+ aging + itd (WAV_FIX)": WAV_FIX,
    "WAV_FIX + highpass 1 kHz": {**WAV_FIX, "sensing.highpass": 1000.0},
    "average + predict + highpass 1 kHz": {**SPEECH_FIX, "sensing.highpass": 1000.0},
    "average + predict + preemphasis 0.97": {**SPEECH_FIX, "sensing.preemphasis": 0.97},
}


def _table_cell(folder: str, signal: str, options: dict, mics: dict, seed: int) -> str:
    if signal == "talking":
        sound, onset = {"kind": "wav", "path": str(Path(folder) / "speech.wav")}, {}
    else:  # the WAVs written once by measure_wav_speech, read by every worker
        sound = ({"kind": "white"} if signal == "white" else
                 {"kind": "wav", "path": str(Path(folder) / "speech-continuous.wav")})
        onset = {"source.gate.onset": 1.0}
    r = _static_speech(sound, True, seed, **onset, **options, **mics)
    return f"{_final_error(r):.3f}" + ("" if r.end_reason == "timeout" else "*")


def measure_wav_speech(seeds=SEEDS, n_jobs: int = 2) -> str:
    """The README's table: final distance error (m, median over the last second; * a run
    that ended against a wall) for each option, signal and pair, seed by seed."""
    import tempfile

    from joblib import Parallel, delayed

    cells = [(name, signal, pair, seed) for name in WAV_TABLE
             for signal in ("talking", "continuous", "white")
             for pair in ("paper", "other") for seed in seeds]  # fmt: skip
    with tempfile.TemporaryDirectory() as folder:
        _speech_wav(Path(folder), True)
        _speech_wav(Path(folder), False)
        out = Parallel(n_jobs=n_jobs)(
            delayed(_table_cell)(folder, signal, WAV_TABLE[name],
                                 {} if pair == "paper" else OTHER_MICS, seed)
            for name, signal, pair, seed in cells
        )  # fmt: skip
    got = dict(zip(cells, out))
    lines = ["| options | signal | paper mics (seeds " + ", ".join(map(str, seeds))
             + "), mean | other mics, mean |", "|---|---|---|---|"]  # fmt: skip
    for name in WAV_TABLE:
        for signal in ("talking", "continuous", "white"):
            row = [name, signal]
            for pair in ("paper", "other"):
                vals = [got[(name, signal, pair, s)] for s in seeds]
                mean = np.mean([float(v.rstrip("*")) for v in vals])
                row.append(" ".join(vals) + f", **{mean:.3f}**")
            lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def _walking_cell(folder: str, options: dict, signal: str, pair: str, seed: int) -> str:
    sound = {"kind": "white"} if signal == "white" else {
        "kind": "wav", "path": str(Path(folder) / f"walk-{signal}.wav")}
    gate = {"source.gate.on": 0.0, "source.gate.off": 0.0,
            "source.gate.onset": 0.0 if signal == "talking" else 1.0}
    sc = load_scenario("intermittent-following").with_overrides(seed=seed, duration=40.0, **{
        "engine": "signal", "acoustics.max_order": 1, "source.signal": sound, **gate,
        **options, **({} if pair == "paper" else OTHER_MICS)})  # fmt: skip
    r = run_scenario(sc)
    half = r.t >= 0.5 * r.t[-1]
    end = "" if r.end_reason == "timeout" else f" (wall at {r.t[-1]:.1f} s)"
    return f"{float(np.mean(np.abs(r.distance[half] - 0.8))):.3f}{end}"


def measure_walking_wav(options: dict = WAV_FIX, seeds=(2, 3), n_jobs: int = 2) -> str:
    """``intermittent-following`` (the speaker walking 0.1 m/s, feed-forward on) on the
    signal engine (image order 1, 40 s) with ``options``: mean |distance - 0.8| (m) over the
    second half, for the WAV speech, the same speech continuous, and white noise."""
    import tempfile

    from joblib import Parallel, delayed

    cells = [(signal, pair, seed) for signal in ("talking", "continuous", "white")
             for pair in ("paper", "other") for seed in seeds]  # fmt: skip
    with tempfile.TemporaryDirectory() as folder:
        for signal, pauses in (("talking", True), ("continuous", False)):
            audio = synth_speech(46.0, 16_000, np.random.default_rng(4), pauses)
            soundfile.write(Path(folder) / f"walk-{signal}.wav",
                            (0.5 * audio / np.max(np.abs(audio))).astype(np.float32), 16_000)
        out = Parallel(n_jobs=n_jobs)(delayed(_walking_cell)(folder, options, *c)
                                      for c in cells)  # fmt: skip
    got = dict(zip(cells, out))
    lines = ["| signal | paper mics (seeds " + ", ".join(map(str, seeds)) + ") | other mics |",
             "|---|---|---|"]  # fmt: skip
    for signal in ("talking", "continuous", "white"):
        lines.append(f"| {signal} | " + " | ".join(
            ", ".join(got[(signal, pair, s)] for s in seeds) for pair in ("paper", "other"))
            + " |")  # fmt: skip
    return "\n".join(lines)


#: The walking speaker under the paper's law: WAV_FIX without the feed-forward, whose rate
#: estimate takes speech's changes of level (a word's onset after a pause) for the source's
#: motion and drives the robot away (walls within 2-6 s, README).
WAV_WALK = {**WAV_FIX, "servo.feedforward.enabled": False}


def _walking_wavs(folder) -> str:
    for signal, pauses in (("talking", True), ("continuous", False)):
        audio = synth_speech(46.0, 16_000, np.random.default_rng(4), pauses)
        soundfile.write(folder / f"walk-{signal}.wav",
                        (0.5 * audio / np.max(np.abs(audio))).astype(np.float32), 16_000)
    return str(folder)


@pytest.mark.parametrize("pair", ["paper", "other"])
def test_a_walking_wav_speaker_is_followed_as_well_as_the_same_speech_continuous(
        tmp_path, pair):  # fmt: skip
    """The speaker walking 0.1 m/s across the lab room (`intermittent-following`, signal
    engine, image order 1, 40 s), the WAV with its pauses against the same speech without
    them, under the paper's law with WAV_FIX (seed 2: 0.172 against 0.289 m over the second
    half on the paper's pair, 0.128 against 0.163 m on the other; seeds 2-5 within the
    ratio, and against white noise too, README). Without the speech options (activity
    detection alone) it is lost: 1.30 and 0.69 m off."""
    folder = _walking_wavs(tmp_path)
    talking = float(_walking_cell(folder, WAV_WALK, "talking", pair, 2))
    continuous = float(_walking_cell(folder, WAV_WALK, "continuous", pair, 2))
    assert talking <= 1.5 * continuous and talking < 0.25
    plain = _walking_cell(folder, {"servo.feedforward.enabled": False}, "talking", pair, 2)
    assert float(plain.split()[0]) > 0.5


def test_with_the_feed_forward_the_walking_wav_speaker_is_backed_into_a_wall(tmp_path):
    """The feed-forward's rate estimate takes speech's changes of level for the source's
    motion: with WAV_FIX (feed-forward on) the other pair's robot backs into the wall
    0.6 m behind its start within 2 s (seed 2; README)."""
    assert "wall" in _walking_cell(_walking_wavs(tmp_path), WAV_FIX, "talking", "other", 2)


if __name__ == "__main__":  # PYTHONPATH=src python tests/test_beyond_intermittent.py [--walking]
    import sys

    if "--walking" in sys.argv:  # --ild: the ILD instead of the ITD; --paper-law: WAV_WALK
        base = WAV_WALK if "--paper-law" in sys.argv else WAV_FIX
        ild = {**base, "servo.task": "ild+energy"}
        seeds = (2, 3, 4, 5) if "--paper-law" in sys.argv else (2, 3)
        print(measure_walking_wav(ild if "--ild" in sys.argv else base, seeds=seeds))
    else:
        print(measure_wav_speech())
