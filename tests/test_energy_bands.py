"""The energy engine's octave-band mode: band powers, per-band rooms, against the broadband
mode where they must agree and against pyroomacoustics' multi-band RIRs where they differ."""

from __future__ import annotations

import numpy as np
import pytest
import soundfile as sf

from auralservo.acoustics.bands import (
    band_air_coefficients,
    band_centers,
    band_coherence_table,
    material_band_absorption,
    signal_band_powers,
    signal_spectrum,
    spectrum_band_powers,
)
from auralservo.acoustics.energy_engine import EnergyEngine, _zone_stats_reference
from auralservo.acoustics.rooms import WALLS, ShoeboxRoom
from auralservo.acoustics.signals import PinkNoise, SpeechShapedNoise, WavFile, WhiteNoise
from auralservo.core.paper import SAMPLE_RATE
from auralservo.experiments.schema import ScenarioError, parse_scenario
from auralservo.experiments.validate_bands import validate_bands

MICS = np.array([[3.0, 2.655, 0.4], [3.0, 2.345, 0.4]])
SRC = np.array([1.5, 2.0, 1.1])
MIXED = {"west": "brickwork", "east": "plasterboard", "south": "curtains_velvet",
         "north": "plasterboard", "floor": "carpet_cotton",
         "ceiling": "ceiling_perforated_gypsum_board"}  # fmt: skip


def flat(n: int = 8193) -> tuple[np.ndarray, np.ndarray]:
    return np.linspace(0.0, SAMPLE_RATE / 2, n), np.ones(n)


def test_band_powers_follow_the_spectrum():
    white, pink, speech = (signal_band_powers(s) for s in
                           (WhiteNoise(), PinkNoise(), SpeechShapedNoise()))  # fmt: skip
    for p in (white, pink, speech):
        assert p.shape == band_centers().shape and abs(p.sum() - 1.0) < 1e-12
    # white: power in proportion to the band's width, the top band (11-24 kHz) over half
    assert white[-1] > 0.5 and white[0] < 0.01
    # pink: equal power per octave (within 15 %) above the lowest band
    assert np.all(np.abs(pink[1:-1] / pink[3] - 1.0) < 0.15)
    # speech-shaped (100-4000 Hz): nothing in the 8 and 16 kHz bands
    assert speech[-2:].sum() < 1e-3 and speech[:6].sum() > 0.99


def test_a_wav_gives_its_measured_spectrum(tmp_path):
    x = PinkNoise().generate(3.0, SAMPLE_RATE, 1)
    path = tmp_path / "pink.wav"
    sf.write(path, x / np.max(np.abs(x)) * 0.5, SAMPLE_RATE, subtype="FLOAT")
    from_wav = signal_band_powers(WavFile(str(path)))
    assert np.max(np.abs(from_wav - signal_band_powers(PinkNoise()))) < 0.03


def test_bad_spectra_are_errors():
    with pytest.raises(ValueError, match="psd"):
        spectrum_band_powers(np.array([0.0, 1.0]), np.array([0.0, 0.0]))
    with pytest.raises(ValueError, match="same length"):
        spectrum_band_powers(np.array([0.0, 1.0, 2.0]), np.array([1.0, 1.0]))
    room = ShoeboxRoom((4.0, 5.0, 3.0), rt60=0.4)
    with pytest.raises(ValueError, match="spectrum"):
        EnergyEngine(room, spectrum=(np.arange(3.0), -np.ones(3)))
    with pytest.raises(ValueError, match="spectrum"):
        EnergyEngine(room, spectrum=5.0)
    with pytest.raises(TypeError, match="generate"):
        signal_spectrum(object())


def test_materials_and_air_per_band():
    velvet = material_band_absorption("curtains_velvet")
    assert len(velvet) == band_centers().size and velvet[0] < 0.1 < 0.3 < velvet[3]
    assert material_band_absorption(0.3) == (0.3,) * band_centers().size
    m = band_air_coefficients()
    assert np.all(np.diff(m) > 0) and m[-1] > 10 * m[3]  # air absorbs the highs most
    room = ShoeboxRoom((5.0, 4.0, 2.8), materials=MIXED)
    assert len(room.band_absorption) == band_centers().size
    assert room.band_absorption[3][2] == velvet[3]  # south wall, 1 kHz
    t = room.band_rt60s
    # hard walls at 125 Hz and air at 16 kHz: the lows ring longest, the highs shortest
    assert t[0] > 1.3 * room.effective_rt60 and t[-1] < 0.8 * room.effective_rt60
    calibrated = ShoeboxRoom((8.0, 6.0, 3.0), rt60=0.58)
    assert len(set(calibrated.band_absorption)) == 1  # flat walls, only the air differs
    assert calibrated.band_rt60s[-1] < calibrated.band_rt60s[0]


def test_flat_walls_without_air_equal_the_broadband_mode():
    """Nothing depends on frequency: every band is the broadband room, whatever the
    spectrum.  With the white kernel's coherence in every band the two modes are the same
    to rounding.  With each band's own (longer) coherence, white noise differs by a few
    hundredths of a dB; pink noise, with a third of its power below 177 Hz where the
    direct sound and the floor's reflection add as amplitudes, is louder."""
    room = ShoeboxRoom((6.0, 5.0, 3.0), materials=0.25, air_absorption=False)
    broad = EnergyEngine(room).statistics(SRC, 0.0, MICS)
    for spectrum in (flat(), signal_spectrum(PinkNoise())):
        eng = EnergyEngine(room, spectrum=spectrum)
        band = eng.statistics(SRC, 0.0, MICS)
        diff = 10 * np.log10(band.mean / broad.mean)
        if spectrum[0].size == 8193:  # white
            assert np.all(np.abs(diff) < 0.05)
            assert np.allclose(band.cov, broad.cov, rtol=0.05)
        else:
            assert np.all(diff > 0.2)
        for _, zb in eng._zones[0].bands:
            zb.coherence = None
            zb.par = eng._pack(zb, 0)
        same = eng.statistics(SRC, 0.0, MICS)
        assert np.allclose(same.mean, broad.mean, rtol=1e-12)
        assert np.allclose(same.cov, broad.cov, rtol=1e-12)


def test_the_compiled_kernel_equals_the_reference_in_band_mode():
    room = ShoeboxRoom((5.0, 4.0, 2.8), materials=MIXED)
    eng = EnergyEngine(room, spectrum=signal_spectrum(SpeechShapedNoise()), noise_power=0.01)
    if not eng._use_kernel:
        pytest.fail("numba is a dependency: the compiled kernel must be in use")
    for src, mics in ((SRC, MICS), (np.array([1.5, 2.0, 0.4]), MICS)):
        got = eng.statistics(src, 0.0, mics)
        mean = np.zeros(2)
        cov = np.zeros((2, 2))
        for share, zb in eng._zones[0].bands:
            m, c = _zone_stats_reference(eng, zb, src, np.array([1.0, 0, 0]), mics, True)
            mean += share * m
            cov += share * c
        assert np.allclose(got.mean, mean, rtol=1e-9) and np.allclose(got.cov, cov, rtol=1e-9)


def test_low_bands_interfere_longer():
    f, p = flat()
    low, high = band_coherence_table(f, p, 0), band_coherence_table(f, p, 7)
    assert low[0] == pytest.approx(1.0) and high[0] == pytest.approx(1.0)
    assert low.size > 20 * high.size
    assert low[16 * 20] > 0.9  # 20 samples apart: still coherent at 125 Hz
    assert abs(high[16 * 20]) < 0.2


def test_the_scenario_key():
    base = {"engine": "energy", "environment": {"zones": [{"size": [6, 5, 3], "rt60": 0.4}]}}
    assert parse_scenario(base)["environment"]["bands"] == "broadband"
    with pytest.raises(ScenarioError, match="environment.bands"):
        parse_scenario({**base, "environment": {**base["environment"], "bands": "third"}})
    from auralservo.experiments.build import ScenarioBuild

    free = parse_scenario({**base, "engine": "freefield",
                           "environment": {**base["environment"], "bands": "octave"}})  # fmt: skip
    with pytest.raises(ScenarioError, match="energy and signal engines"):
        _ = ScenarioBuild(free).spectrum
    sc = parse_scenario({**base, "environment": {**base["environment"], "bands": "octave"},
                         "source": {"signal": {"kind": "pink"}}})  # fmt: skip
    spectrum = ScenarioBuild(sc).spectrum
    assert np.allclose(spectrum_band_powers(*spectrum), signal_band_powers(PinkNoise()))


def test_band_mode_against_pyroomacoustics_multiband_rirs():
    """Pink noise in a room of named materials: the broadband mode misses the lows that
    ring longest and interfere (-3 dB); the band mode follows the multi-band ground truth."""
    (rep,) = validate_bands(rooms=["office 5 x 4 x 2.8 m"], signals=["pink"], n_poses=3,
                            windows=10)  # fmt: skip
    band, broad = rep.octave["pink"].stats(), rep.broadband["pink"].stats()
    assert abs(band["level_mean"]) < 0.5 and band["level_max"] < 1.5
    assert band["ild_max"] < 0.8
    assert abs(band["level_mean"]) < abs(broad["level_mean"]) - 1.0
    # the broadband mode with the materials weighted by the source's band shares is nearer
    weighted = rep.weighted["pink"].stats()
    assert abs(weighted["level_mean"]) < abs(broad["level_mean"]) - 0.5


def test_broadband_materials_are_weighted_by_the_source_spectrum():
    """Named materials averaged with the source's band shares (pyroomacoustics' resampled
    coefficients), all walls scaled by one factor so that the broadband model's Sabine
    reverberant energy with air equals the band-weighted one; a pink source weights the
    lows, where carpet absorbs little; bad shares are refused."""
    from auralservo.experiments.validate_bands import BAND_ROOMS

    shares = signal_band_powers(PinkNoise())
    size, mats = BAND_ROOMS["office 5 x 4 x 2.8 m"]
    room = ShoeboxRoom(size, materials=mats, band_weights=tuple(shares))
    coeffs = np.array([material_band_absorption(mats[w]) for w in WALLS])  # (6, 8)
    k = np.array(room.wall_absorption) / (coeffs @ shares)
    assert np.allclose(k, k[0], rtol=1e-12)  # one factor for every wall
    areas = np.array(room.wall_areas)
    air = 4.0 * band_air_coefficients() * room.volume
    white = spectrum_band_powers(np.array([0.0, 1e6]), np.array([1.0, 1.0]))
    model = float(white @ (1.0 / (areas @ np.array(room.wall_absorption) + air)))
    assert model == pytest.approx(float(shares @ (1.0 / (areas @ coeffs + air))), rel=1e-6)
    carpet = ShoeboxRoom((5.0, 4.0, 2.8), materials="carpet_cotton", band_weights=tuple(shares))
    white_carpet = ShoeboxRoom((5.0, 4.0, 2.8), materials="carpet_cotton",
                               band_weights=tuple(signal_band_powers(WhiteNoise())))  # fmt: skip
    assert carpet.wall_absorption[0] < white_carpet.wall_absorption[0]
    # coefficients, and rt60 zones, do not depend on the weights
    flat = ShoeboxRoom((5.0, 4.0, 2.8), materials=0.3, band_weights=tuple(shares))
    assert flat.wall_absorption == (0.3,) * 6
    for bad in ((1.0,) * 3, (-1.0,) + (1.0,) * 7, (0.0,) * 8, (float("nan"),) * 8):
        with pytest.raises(ValueError, match="band_weights"):
            ShoeboxRoom((5.0, 4.0, 2.8), materials="carpet_cotton", band_weights=bad)


def test_scenario_weights_materials_by_its_source_and_reports_band_t30s():
    """A scenario of named materials in the broadband mode weights them by its source's
    band shares; the resolved scenario lists each band's T30 in the octave-band mode."""
    from auralservo.experiments.build import build_environment
    from auralservo.experiments.schema import zone_calibration_lines

    zone = {"size": [4, 3, 2.5], "materials": "ceiling_perforated_gypsum_board"}
    base = {"engine": "energy", "environment": {"zones": [zone]},
            "source": {"signal": {"kind": "pink"}}}  # fmt: skip
    room = build_environment(parse_scenario(base)).zones[0]
    assert room.band_weights == pytest.approx(tuple(signal_band_powers(PinkNoise())))
    octave = parse_scenario({**base, "environment": {"zones": [zone], "bands": "octave"}})
    assert build_environment(octave).zones[0].band_weights is None  # the bands do it
    lines = zone_calibration_lines(octave.data)
    band_line = [ln for ln in lines if "octave-band T30" in ln]
    assert len(band_line) == 1
    t30s = [float(x.split()[-1]) for x in band_line[0].split(":", 2)[2].split(",")]
    assert t30s == pytest.approx(room.band_rt60s, abs=5e-4)
    broad_lines = zone_calibration_lines(parse_scenario(base).data)
    assert not any("octave-band T30" in ln for ln in broad_lines)
    assert "weighted by the source's octave-band shares" in broad_lines[0]
    assert f"wall absorption {room.mean_absorption:.4f}" in broad_lines[0]
