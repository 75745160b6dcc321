"""Tests for auralservo.acoustics.signals."""

from __future__ import annotations

import math

import numpy as np
import pytest
import soundfile
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.signal import welch

from auralservo.acoustics.signals import (
    SIGNAL_KINDS,
    IntermittentSource,
    PinkNoise,
    QuadrotorNoise,
    Signal,
    SpeechShapedNoise,
    WavFile,
    WhiteNoise,
    as_rng,
    make_signal,
)

FS = 16000

RANDOM_SIGNALS = [
    WhiteNoise(),
    PinkNoise(),
    SpeechShapedNoise(),
    IntermittentSource(),
    QuadrotorNoise(),
]


def frame_energies(x: np.ndarray, frame: int) -> np.ndarray:
    n = x.size // frame * frame
    return np.mean(x[:n].reshape(-1, frame) ** 2, axis=1)


def runs(mask: np.ndarray) -> list[tuple[bool, int, int]]:
    """(value, start, length) of the runs of a boolean mask."""
    edges = np.flatnonzero(np.diff(mask.astype(np.int8))) + 1
    starts = np.concatenate([[0], edges])
    ends = np.concatenate([edges, [mask.size]])
    return [(bool(mask[s]), int(s), int(e - s)) for s, e in zip(starts, ends, strict=True)]


def slope_db_per_decade(x: np.ndarray, fs: int, lo: float, hi: float) -> float:
    f, p = welch(x, fs=fs, nperseg=4096)
    sel = (f >= lo) & (f <= hi)
    return float(np.polyfit(np.log10(f[sel]), 10 * np.log10(p[sel]), 1)[0])


# --- rng handling -------------------------------------------------------------


def test_as_rng_passes_generators_through_and_seeds_reproducibly() -> None:
    g = np.random.default_rng(5)
    assert as_rng(g) is g
    assert as_rng(7).random() == as_rng(7).random()
    assert as_rng(np.random.SeedSequence(3)).random() == np.random.default_rng(3).random()
    with pytest.raises(ValueError, match="seed"):
        as_rng("not a seed")  # type: ignore[arg-type]


@pytest.mark.parametrize("sig", RANDOM_SIGNALS, ids=lambda s: type(s).__name__)
def test_same_seed_same_array_different_seed_different_array(sig: Signal) -> None:
    a = sig.generate(0.5, FS, 123)
    b = sig.generate(0.5, FS, np.random.default_rng(123))
    c = sig.generate(0.5, FS, 124)
    assert a.dtype == np.float64 and a.ndim == 1 and a.size == 8000
    assert np.all(np.isfinite(a))
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


@pytest.mark.parametrize("sig", RANDOM_SIGNALS, ids=lambda s: type(s).__name__)
def test_generation_leaves_global_numpy_state_untouched(sig: Signal) -> None:
    # reading the legacy global state only, to prove nothing draws from it
    before = np.random.get_state()[1].copy()  # noqa: NPY002
    sig.generate(0.2, FS, 1)
    sig.generate(0.2, FS, None)
    np.testing.assert_array_equal(np.random.get_state()[1], before)  # noqa: NPY002


@settings(max_examples=25, deadline=None)
@given(
    duration=st.floats(min_value=0.001, max_value=0.2),
    fs=st.sampled_from([8000, 16000, 22050, 44100, 48000]),
    idx=st.integers(min_value=0, max_value=len(RANDOM_SIGNALS) - 1),
)
def test_length_is_round_duration_times_fs(duration: float, fs: int, idx: int) -> None:
    x = RANDOM_SIGNALS[idx].generate(duration, fs, 0)
    assert x.shape == (round(duration * fs),)


@pytest.mark.parametrize("duration", [0.0, -1.0, math.nan, math.inf])
def test_bad_duration_is_rejected(duration: float) -> None:
    with pytest.raises(ValueError, match="duration"):
        WhiteNoise().generate(duration, FS, 0)


@pytest.mark.parametrize("fs", [0, -16000, 16000.5, math.nan])
def test_bad_fs_is_rejected(fs: float) -> None:
    with pytest.raises(ValueError, match="fs"):
        PinkNoise().generate(0.1, fs, 0)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("factory", "match"),
    [
        (lambda: WhiteNoise(power=-1.0), "power"),
        (lambda: WhiteNoise(power=math.nan), "power"),
        (lambda: PinkNoise(fmin=0.0), "fmin"),
        (lambda: PinkNoise(fmin=100.0, fmax=50.0), "fmax"),
        (lambda: SpeechShapedNoise(band=(4000.0, 100.0)), "band"),
        (lambda: SpeechShapedNoise(modulation_depth=1.5), "modulation_depth"),
        (lambda: IntermittentSource(burst=(1.0, 0.5)), "burst"),
        (lambda: IntermittentSource(silence=(0.0, 0.5)), "silence"),
        (lambda: IntermittentSource(attack=-0.1), "attack"),
        (lambda: IntermittentSource(power=-2.0), "power"),
        (lambda: IntermittentSource(carrier=3.0), "carrier"),  # type: ignore[arg-type]
        (lambda: QuadrotorNoise(harmonics=0), "harmonics"),
        (lambda: QuadrotorNoise(harmonics=10**9), r"harmonics must lie in \[1, 100\]"),
        (lambda: QuadrotorNoise(blade_pass_hz=(100.0,) * 17), "at most 16 rotors"),
        (lambda: IntermittentSource(burst=(1e-9, 1e-9)), "burst: min must be at least 0.001 s"),
        (lambda: QuadrotorNoise(blade_pass_hz=(100.0, -5.0)), "blade_pass_hz"),
        (lambda: QuadrotorNoise(am_depth=1.2), "am_depth"),
        (lambda: QuadrotorNoise(jitter=-0.1), "jitter"),
        (lambda: QuadrotorNoise(broadband_db=math.inf), "broadband_db"),
    ],
)
def test_invalid_parameters_raise_clear_value_errors(factory, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        factory()


# --- white noise --------------------------------------------------------------


def test_white_noise_power_gaussianity_and_flat_spectrum() -> None:
    n = 32000
    x = WhiteNoise(power=2.5).generate(n / FS, FS, 11)
    # sample mean square of n Gaussian samples: relative std sqrt(2/n) ~ 0.8 %
    assert abs(np.mean(x**2) / 2.5 - 1) < 5 * math.sqrt(2 / n)
    assert abs(np.mean(x)) < 5 * math.sqrt(2.5 / n)
    # excess kurtosis of a Gaussian is 0, sample std ~ sqrt(24/n) ~ 0.027
    z = x / x.std()
    assert abs(np.mean(z**4) - 3) < 5 * math.sqrt(24 / n)
    assert abs(slope_db_per_decade(x, FS, 100, 6000)) < 1.0


# --- pink noise ---------------------------------------------------------------


@pytest.mark.parametrize("fs", [16000, 48000])
def test_pink_noise_has_minus_ten_db_per_decade_and_exact_power(fs: int) -> None:
    x = PinkNoise(power=0.3).generate(2.0, fs, 2)
    assert np.mean(x**2) == pytest.approx(0.3, rel=1e-12)
    # welch with 4096 samples averages ~15-45 segments: the fitted slope over
    # ~1.6 decades is within about +-0.5 dB/decade; allow 1.5.
    assert slope_db_per_decade(x, fs, 100, 6000) == pytest.approx(-10.0, abs=1.5)


def test_pink_noise_is_empty_below_fmin_and_above_fmax() -> None:
    n = 16000
    x = PinkNoise(fmin=200.0, fmax=2000.0).generate(n / FS, FS, 4)
    spec = np.abs(np.fft.rfft(x)) ** 2
    f = np.fft.rfftfreq(n, 1 / FS)
    out = (f < 200) | (f > 2000)
    assert spec[out].sum() < 1e-20 * spec.sum()


def test_pink_noise_fmin_above_nyquist_is_an_error() -> None:
    with pytest.raises(ValueError, match="Nyquist"):
        PinkNoise(fmin=5000.0).generate(0.1, 8000, 0)


# --- speech-shaped carrier -----------------------------------------------------


def test_speech_shaped_noise_is_band_limited_and_syllabically_modulated() -> None:
    x = SpeechShapedNoise(syllable_rate_hz=4.0, modulation_depth=0.5).generate(2.0, FS, 8)
    f, p = welch(x, fs=FS, nperseg=2048)
    in_band = (f >= 100) & (f <= 4000)
    assert p[in_band].sum() / p.sum() > 0.97
    e = frame_energies(x, 400)  # 25 ms frames, 40 Hz envelope sampling
    spec = np.abs(np.fft.rfft(e - e.mean()))
    fe = np.fft.rfftfreq(e.size, 400 / FS)
    assert fe[np.argmax(spec)] == pytest.approx(4.0, abs=0.5)


# --- wav files ----------------------------------------------------------------


def write_wav(path, data: np.ndarray, fs: int, subtype: str = "FLOAT") -> None:
    soundfile.write(str(path), data, fs, subtype=subtype)


def test_wav_file_is_resampled_to_the_requested_rate(tmp_path) -> None:
    fs_file = 8000
    t = np.arange(int(0.5 * fs_file)) / fs_file
    path = tmp_path / "tone.wav"
    write_wav(path, 0.5 * np.sin(2 * np.pi * 440 * t), fs_file)
    y = WavFile(path).generate(0.5, FS, None)
    assert y.shape == (8000,)
    spec = np.abs(np.fft.rfft(y * np.hanning(y.size)))
    f = np.fft.rfftfreq(y.size, 1 / FS)
    assert f[np.argmax(spec)] == pytest.approx(440, abs=2.0)
    # amplitude is preserved by the polyphase resampler (away from the edges)
    assert np.max(np.abs(y[1000:-1000])) == pytest.approx(0.5, rel=0.02)


def test_wav_file_loops_or_zero_pads(tmp_path) -> None:
    rng = np.random.default_rng(0)
    data = rng.uniform(-0.5, 0.5, 1000)
    path = tmp_path / "noise.wav"
    write_wav(path, data, FS)
    looped = WavFile(path, loop=True).generate(0.25, FS, None)  # 4000 samples
    np.testing.assert_allclose(looped[:1000], data, atol=1e-7)
    np.testing.assert_array_equal(looped[:1000], looped[1000:2000])
    np.testing.assert_array_equal(looped[:1000], looped[3000:4000])
    padded = WavFile(path, loop=False).generate(0.25, FS, None)
    np.testing.assert_allclose(padded[:1000], data, atol=1e-7)
    assert np.all(padded[1000:] == 0)
    short = WavFile(path).generate(0.01, FS, None)
    np.testing.assert_allclose(short, data[:160], atol=1e-7)


def test_wav_file_channel_selection_and_power_normalisation(tmp_path) -> None:
    rng = np.random.default_rng(1)
    stereo = np.stack([rng.uniform(-0.1, 0.1, 800), rng.uniform(-0.9, 0.9, 800)], axis=1)
    path = tmp_path / "stereo.wav"
    write_wav(path, stereo, FS)
    right = WavFile(path, channel=1).generate(0.05, FS, None)
    np.testing.assert_allclose(right, stereo[:, 1], atol=1e-7)
    norm = WavFile(path, channel=0, power=0.2).generate(0.05, FS, None)
    assert np.mean(norm**2) == pytest.approx(0.2, rel=1e-9)
    np.testing.assert_allclose(
        norm / np.linalg.norm(norm), stereo[:, 0] / np.linalg.norm(stereo[:, 0]), atol=1e-6
    )


def test_wav_file_errors_name_the_path(tmp_path) -> None:
    """Every bad file is refused when the signal is built, before anything runs."""
    missing = tmp_path / "nope.wav"
    with pytest.raises(FileNotFoundError, match="nope.wav"):
        WavFile(missing)
    mono = tmp_path / "mono.wav"
    write_wav(mono, np.zeros(100) + 0.1, FS)
    with pytest.raises(ValueError, match=r"channel 1 .*mono\.wav.*1 channel"):
        WavFile(mono, channel=1)
    with pytest.raises(ValueError, match="channel"):
        WavFile(mono, channel=-1)
    empty = tmp_path / "empty.wav"
    write_wav(empty, np.zeros(0), FS)
    with pytest.raises(ValueError, match=r"empty\.wav.*empty"):
        WavFile(empty)
    bad = tmp_path / "nan.wav"
    data = np.full(100, 0.1)
    data[50] = np.nan
    write_wav(bad, data, FS)
    with pytest.raises(ValueError, match=r"nan\.wav.*non-finite"):
        WavFile(bad)
    text = tmp_path / "text.wav"
    text.write_text("this is not audio")
    with pytest.raises(ValueError, match="text.wav"):
        WavFile(text)
    silent = tmp_path / "silent.wav"
    write_wav(silent, np.zeros(100), FS)
    for power in (None, 1.0):
        with pytest.raises(ValueError, match=r"silent\.wav.*is silent"):
            WavFile(silent, power=power)


# --- intermittent source ---------------------------------------------------------


def test_intermittent_bursts_and_silences_follow_the_schedule() -> None:
    src = IntermittentSource(burst=(0.3, 0.6), silence=(0.2, 0.4), power=0.7, attack=0.01)
    x, active = src.generate_with_activity(2.0, FS, 21)
    assert x.shape == active.shape == (32000,)
    np.testing.assert_array_equal(src.activity(2.0, FS, 21), active)
    assert np.all(x[~active] == 0.0)
    assert np.mean(x[active] ** 2) == pytest.approx(0.7, rel=1e-12)
    r = runs(active)
    assert r[0][0] is True  # starts with a burst
    assert len(r) >= 4  # 2 s holds at least two bursts and two silences
    for on, _, length in r[:-1]:  # the last run may be truncated by the end
        lo, hi = src.burst if on else src.silence
        assert lo * FS - 1 <= length <= hi * FS + 1


def test_intermittent_start_silent_and_deterministic_schedule() -> None:
    src = IntermittentSource(start_silent=True)
    a = src.activity(1.5, FS, 3)
    assert not a[0]
    np.testing.assert_array_equal(a, src.activity(1.5, FS, 3))
    assert not np.array_equal(a, src.activity(1.5, FS, 4))


def test_intermittent_ramps_have_no_clicks() -> None:
    attack = 0.01
    src = IntermittentSource(attack=attack)
    env = src.envelope(2.0, FS, 5)
    assert env.min() >= 0.0 and env.max() <= 1.0
    m = round(attack * FS)
    # a raised-cosine ramp of m samples rises by at most pi / (2 m) per sample
    assert np.max(np.abs(np.diff(env))) <= math.pi / (2 * m) + 1e-12
    # each burst starts near zero and reaches full gain after the ramp
    for on, start, length in runs(env > 0)[:-1]:
        if on:
            assert env[start] < 1e-3
            assert env[start + m] == 1.0 and length > 2 * m


def test_intermittent_with_custom_carrier() -> None:
    src = IntermittentSource(carrier=WhiteNoise(), power=2.0)
    x, active = src.generate_with_activity(1.0, FS, 9)
    assert np.mean(x[active] ** 2) == pytest.approx(2.0, rel=1e-12)
    # the white carrier is not band-limited: energy above 4 kHz is substantial
    f, p = welch(x, fs=FS, nperseg=1024)
    assert p[f > 4000].sum() / p.sum() > 0.3


# --- quadrotor ----------------------------------------------------------------


def test_quadrotor_has_peaks_at_blade_passing_frequencies() -> None:
    bp = (180.0, 190.0, 200.0, 210.0)
    x = QuadrotorNoise(blade_pass_hz=bp).generate(2.0, FS, 6)
    assert np.mean(x**2) == pytest.approx(1.0, rel=1e-12)
    f, p = welch(x, fs=FS, nperseg=8192)  # ~2 Hz resolution
    floor = np.median(p[(f > 100) & (f < 3000)])
    for f0 in bp:
        near = np.abs(f - f0) <= 4.0
        assert 10 * np.log10(p[near].max() / floor) > 15.0
    # second harmonics are present too
    near2 = np.abs(f - 2 * 195.0) <= 25.0
    assert 10 * np.log10(p[near2].max() / floor) > 10.0
    # and a valley (broadband floor only) between the fundamentals and the 2nd harmonics
    gap = (f > 260) & (f < 320)
    peak = p[(f > 170) & (f < 220)].max()
    assert 10 * np.log10(peak / p[gap].mean()) > 15.0


def test_quadrotor_is_non_stationary_compared_to_white_noise() -> None:
    frame = int(0.05 * FS)
    quad = QuadrotorNoise().generate(2.0, FS, 7)
    white = WhiteNoise().generate(2.0, FS, 7)
    cv_q = np.std(frame_energies(quad, frame)) / np.mean(frame_energies(quad, frame))
    cv_w = np.std(frame_energies(white, frame)) / np.mean(frame_energies(white, frame))
    # white noise: chi-square with 800 dof, CV ~ sqrt(2/800) = 0.05
    assert cv_w < 0.1
    assert cv_q > 3 * cv_w
    # without amplitude modulation it is much steadier (only rotor beating remains)
    steady = QuadrotorNoise(am_depth=0.0).generate(2.0, FS, 7)
    cv_s = np.std(frame_energies(steady, frame)) / np.mean(frame_energies(steady, frame))
    assert cv_s < cv_q


def test_quadrotor_skips_harmonics_above_nyquist() -> None:
    x = QuadrotorNoise(blade_pass_hz=(1500.0,), harmonics=5, broadband_db=None).generate(
        1.0, 8000, 1
    )
    f, p = welch(x, fs=8000, nperseg=4096)
    assert np.all(np.isfinite(x))
    assert p[np.abs(f - 3000) < 80].max() > 1e3 * np.median(p)  # 2nd harmonic kept


# --- factory ------------------------------------------------------------------


def test_make_signal_builds_every_kind(tmp_path) -> None:
    path = tmp_path / "a.wav"
    write_wav(path, np.ones(10) * 0.1, FS)
    assert make_signal("white", power=2.0) == WhiteNoise(power=2.0)
    assert make_signal("pink", fmin=50.0) == PinkNoise(fmin=50.0)
    assert isinstance(make_signal("speech_shaped", band=[200, 3000]), SpeechShapedNoise)
    assert make_signal("wav", path=str(path), loop=False) == WavFile(str(path), loop=False)
    q = make_signal("quadrotor", blade_pass_hz=[100, 110], harmonics=3)
    assert q == QuadrotorNoise(blade_pass_hz=(100.0, 110.0), harmonics=3)
    i = make_signal("intermittent", burst=[0.2, 0.4], carrier={"kind": "white", "power": 3.0})
    assert i.burst == (0.2, 0.4) and i.carrier == WhiteNoise(power=3.0)
    assert set(SIGNAL_KINDS) >= {"white", "pink", "wav", "intermittent", "quadrotor"}


def test_make_signal_errors_name_kind_and_parameter() -> None:
    with pytest.raises(ValueError, match=r"'brown'.*white"):
        make_signal("brown")
    with pytest.raises(ValueError, match=r"'sigma'.*valid parameters: power"):
        make_signal("white", sigma=1.0)
    with pytest.raises(ValueError, match="kind"):
        make_signal("intermittent", carrier={"power": 1.0})
    with pytest.raises(ValueError, match="power"):
        make_signal("pink", power=-1)
