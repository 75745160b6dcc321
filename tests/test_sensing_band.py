"""The sensing band: energies over the audio pre-emphasised or high-passed, the filter's
state carried across blocks, the same at teaching and at run time."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import sosfilt

import auralservo as asv
from auralservo.experiments.schema import ScenarioError, load_scenario
from auralservo.sensing.energies import AudioInputError, StreamingEnergyEstimator
from auralservo.sensing.preemphasis import FULL_BAND, BandFilter, SensingBand

FS = asv.StreamingEnergyEstimator().fs
WINDOW = StreamingEnergyEstimator().window_length


def _noise(seed: int, n: int) -> np.ndarray:
    return np.random.default_rng(seed).normal(size=(n, 2)) * np.array([1.0, 0.5])


def _feed(est: StreamingEnergyEstimator, data: np.ndarray, sizes) -> list:
    out, pos = [], 0
    for size in sizes:
        out.extend(est.update(data[pos:pos + size]))
        pos += size
    return out


def test_preemphasis_is_the_first_difference_of_its_equation():
    x = _noise(1, 3 * WINDOW)
    a = 0.97
    y = x.copy()
    y[1:] -= a * x[:-1]  # y[n] = x[n] - a x[n-1], the signal silent before it starts
    readings = StreamingEnergyEstimator(hop=1, band=SensingBand(preemphasis=a)).update(x)
    for r in readings:
        expected = asv.frame_energies(y[r.sample - WINDOW:r.sample])
        assert (r.e_left, r.e_right) == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("band", [SensingBand(preemphasis=0.95), SensingBand(highpass=800.0),
                                  SensingBand(preemphasis=0.9, highpass=300.0, order=4)],
                         ids=["preemphasis", "highpass", "both"])  # fmt: skip
def test_blocks_of_any_length_give_the_whole_signal_filtered_at_once(band):
    x = _noise(2, 8 * WINDOW + 77)
    whole = sosfilt(band.sos(FS), x, axis=0)
    sizes = [256] * 7 + [1, 999, 3000, 13] + [256] * 30
    sizes.append(len(x) - sum(sizes))
    readings = _feed(StreamingEnergyEstimator(hop=1, band=band), x, sizes)
    assert len(readings) > 10
    for r in readings:
        expected = asv.frame_energies(whole[r.sample - WINDOW:r.sample])
        assert (r.e_left, r.e_right) == pytest.approx(expected, rel=1e-9)


@pytest.mark.parametrize("order", [2, 4])
def test_the_highpass_passes_and_stops_as_a_butterworth_does(order):
    """|H(f)|^2 = 1 / (1 + (fc/f)^(2N)) for a Butterworth high-pass (bilinear: close to it
    far below Nyquist)."""
    fc, t = 1000.0, np.arange(FS) / FS
    band = SensingBand(highpass=fc, order=order)
    for f in (250.0, 1000.0, 4000.0):
        tone = np.sqrt(2.0) * np.sin(2 * np.pi * f * t)  # unit mean square
        est = StreamingEnergyEstimator(band=band)
        reading = est.update(np.column_stack([tone, tone]))[-1]
        gain = 1.0 / (1.0 + (fc / f) ** (2 * order))
        assert reading.e_left == pytest.approx(gain, rel=0.03, abs=1e-4)


def test_the_full_band_is_the_papers_energies():
    x = _noise(3, 2 * WINDOW)
    assert not FULL_BAND.enabled and FULL_BAND.sos(FS) is None
    plain = StreamingEnergyEstimator(hop=1).update(x)
    assert StreamingEnergyEstimator(hop=1, band=SensingBand(0.0, 0.0)).update(x) == plain
    assert plain[0][1:] == pytest.approx(asv.frame_energies(x[:WINDOW]), rel=1e-12)


def test_reset_and_a_rejected_block_keep_the_filter_consistent():
    x = _noise(4, 3 * WINDOW)
    band = SensingBand(highpass=500.0)
    reference = StreamingEnergyEstimator(hop=1, band=band).update(x)
    est = StreamingEnergyEstimator(hop=1, band=band)
    est.update(_noise(5, 1000))
    est.reset()  # forgets the filter's state too
    got = est.update(x[:1500])
    with pytest.raises(AudioInputError):
        est.update(np.full((300, 2), np.nan))  # rejected before the filter runs
    got += est.update(x[1500:])
    assert got == reference


@pytest.mark.parametrize("kwargs, error", [
    ({"preemphasis": 1.0}, ValueError), ({"preemphasis": -0.1}, ValueError),
    ({"preemphasis": float("nan")}, ValueError), ({"preemphasis": "0.97"}, TypeError),
    ({"highpass": -5.0}, ValueError), ({"highpass": float("inf")}, ValueError),
    ({"highpass": True}, TypeError), ({"order": 0}, ValueError), ({"order": 2.0}, ValueError),
])  # fmt: skip
def test_bad_bands_raise_naming_the_argument(kwargs, error):
    with pytest.raises(error, match=next(iter(kwargs))):
        SensingBand(**kwargs)


def test_a_cutoff_at_or_above_nyquist_is_refused_by_the_estimator():
    with pytest.raises(ValueError, match="Nyquist"):
        StreamingEnergyEstimator(fs=16000, band=SensingBand(highpass=8000.0))
    with pytest.raises(TypeError, match="band"):
        StreamingEnergyEstimator(band=0.97)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="preemphasis or highpass"):
        BandFilter(FULL_BAND, FS)


def test_the_scenario_keys_are_validated():
    sc = load_scenario("paper-positioning")
    with pytest.raises(ScenarioError, match="sensing.preemphasis"):
        sc.with_overrides(**{"sensing.preemphasis": 1.5})
    with pytest.raises(ScenarioError, match="sensing.highpass"):
        sc.with_overrides(**{"sensing.highpass": -1.0})
    with pytest.raises(ScenarioError, match='sensing.highpass.*engine = "signal"'):
        sc.with_overrides(**{"engine": "energy", "sensing.highpass": 1000.0})
    ok = sc.with_overrides(**{"engine": "signal", "sensing.highpass": 1000.0})
    assert ok["sensing"]["highpass"] == 1000.0


def test_the_live_path_teaches_and_runs_on_the_same_band():
    """teach_from_blocks and the live WindowScheduler take the band, and read the
    estimator's energies with it: E* taught high-passed is what the run reads there."""
    from auralservo.live.sources import WindowScheduler
    from auralservo.live.teach import teach_from_blocks

    band = SensingBand(highpass=1000.0)
    rng = np.random.default_rng(7)
    low = np.cumsum(rng.normal(size=(4 * FS, 2)), axis=0) * 1e-3  # mostly below 1 kHz
    low = 0.1 * (low - low.mean(axis=0)) / low.std()
    full = teach_from_blocks([low])
    taught = teach_from_blocks([low], band=band)
    assert taught.energy < 0.1 * full.energy  # the band is applied at teaching
    reference = StreamingEnergyEstimator(band=band).update(low)
    assert taught.energy == pytest.approx(np.mean([(r.e_left + r.e_right) / 2
                                                   for r in reference]), rel=1e-9)  # fmt: skip
    scheduler = WindowScheduler(rate=FS / WINDOW, band=band)
    windows = [w for k in range(0, len(low), 256)
               if (w := scheduler.feed(low[k:k + 256], 0.0)) is not None]  # fmt: skip
    run = np.mean([(w.e_left + w.e_right) / 2 for w in windows])
    assert run == pytest.approx(taught.energy, rel=0.05)


def test_the_desired_file_keeps_the_band_it_was_taught_in(tmp_path):
    from auralservo.live.desired import DesiredFileError, load_desired, save_desired
    from auralservo.live.teach import teach_from_blocks

    x = 0.1 * _noise(8, 2 * FS)
    taught = teach_from_blocks([x], band=SensingBand(preemphasis=0.95, highpass=300.0))
    back = load_desired(save_desired(taught, tmp_path / "desired.toml"))
    assert back == taught and back.band == SensingBand(0.95, 300.0, 2)
    text = (tmp_path / "desired.toml").read_text().replace("highpass = 300.0",
                                                             "highpass = -1.0")  # fmt: skip
    (tmp_path / "bad.toml").write_text(text)
    with pytest.raises(DesiredFileError, match="highpass"):
        load_desired(tmp_path / "bad.toml")


@pytest.mark.parametrize("highpass", [0.0, 1000.0])
def test_replay_reads_the_energies_over_the_band(tmp_path, highpass):
    """A 200 Hz hum on the right channel only, after 2 s of balanced noise: over the full
    band the right is louder and the robot turns right; high-passed at 1 kHz (taught and
    replayed alike) the hum is gone and it does not turn."""
    import csv

    import soundfile as sf

    from auralservo.cli import main

    rng = np.random.default_rng(9)
    noise = 0.1 * rng.normal(size=(int(3.5 * FS), 2))
    t = np.arange(len(noise)) / FS
    noise[2 * FS:, 1] += 0.06 * np.sin(2 * np.pi * 200.0 * t[2 * FS:])  # right: +1.4 dB
    sf.write(tmp_path / "rec.wav", noise.astype(np.float32), FS, subtype="FLOAT")
    out = tmp_path / "out"
    assert main(["replay", str(tmp_path / "rec.wav"), "--out", str(out), "--no-plot",
                 "--highpass", str(highpass)]) == 0  # fmt: skip
    with (out / "replay.csv").open() as fh:
        omega = np.array([float(r["omega"]) for r in csv.DictReader(fh)])
    if highpass:  # balanced, up to each window's own fluctuation
        assert abs(np.median(omega[-20:])) < 0.03
    else:
        assert np.all(omega[-20:] < -0.05)
