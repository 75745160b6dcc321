"""The signal engine's compiled parts and its octave-band mode.

The compiled RIR builder and the chunked tail convolution must give the NumPy
reference's numbers; the band mode must equal the broadband mode where nothing depends
on frequency, and agree with the energy engine's band mode where it does."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import fftconvolve

from auralservo.acoustics._rir_kernel import build_band_early, build_early
from auralservo.acoustics.band_rirs import BandRIRs, band_lead, band_responses, merged_responses
from auralservo.acoustics.bands import signal_spectrum
from auralservo.acoustics.directivity import Cardioid
from auralservo.acoustics.energy_engine import EnergyEngine
from auralservo.acoustics.fixed_filter import ChunkedFilter
from auralservo.acoustics.rir import RIRModel
from auralservo.acoustics.rooms import Environment, ShoeboxRoom
from auralservo.acoustics.signal_engine import SignalEngine
from auralservo.acoustics.signals import PinkNoise, WhiteNoise
from auralservo.core.paper import SAMPLE_RATE, WINDOW_LENGTH

FS = SAMPLE_RATE
MICS = np.array([[2.0, 1.655, 0.4], [2.0, 1.345, 0.4]])
SRC = np.array([3.2, 2.1, 1.1])
# small and dry: its per-band T30s are quick to compute
DRY = ShoeboxRoom((4.0, 3.0, 2.5), materials=0.5, air_absorption=False)
# named materials, absorbent enough for its per-band T30s (0.14-0.54 s) to be quick
MIXED = ShoeboxRoom((4.0, 3.0, 2.5), materials={
    "west": "mineral_wool_50mm_70kgm3", "east": "plasterboard",
    "south": "perforated_veneered_chipboard", "north": "brickwork", "floor": "carpet_cotton",
    "ceiling": "ceiling_perforated_gypsum_board"})  # fmt: skip


def test_the_compiled_builder_equals_the_numpy_reference():
    model = RIRModel(DRY, directivity=Cardioid(0.5))
    amp, dist = model.early_amplitudes(SRC, 0.7, MICS)
    assert np.array_equal(build_early(model, amp, dist), model.build(amp, dist))
    dist = dist.copy()
    dist[:, 7] = 60.0  # a path longer than the early part: its taps are dropped
    assert np.array_equal(build_early(model, amp, dist), model.build(amp, dist))
    bands = np.stack([amp, 0.5 * amp, 2.0 * amp])
    per_band = build_band_early(model, bands, dist)
    for b, k in enumerate((1.0, 0.5, 2.0)):
        np.testing.assert_allclose(per_band[b], k * model.build(amp, dist), rtol=1e-12,
                                   atol=1e-15)  # fmt: skip


@pytest.mark.parametrize("loop", [True, False])
def test_the_chunked_filter_equals_a_plain_convolution(loop):
    rng = np.random.default_rng(0)
    x = rng.standard_normal(3000)
    h = rng.standard_normal((2, 700))

    def segment(a: int, b: int) -> np.ndarray:
        if loop:
            return np.take(x, np.arange(a, b) % x.size)
        idx = np.arange(a, b)
        return np.where((idx >= 0) & (idx < x.size), x[np.clip(idx, 0, x.size - 1)], 0.0)

    cf = ChunkedFilter(segment, h)
    cf.chunk = 1000  # several chunks in this short stream
    cf.nf = 1000 + h.shape[1] - 1
    cf._spectra = np.fft.rfft(h, cf.nf, axis=1)
    n = 2 * x.size if loop else x.size + 500
    got = np.concatenate([cf.block(i, 333) for i in range(0, n, 333)], axis=1)[:, :n]
    src = np.tile(x, 3) if loop else np.concatenate([x, np.zeros(1000)])
    start = x.size if loop else 0
    pad = np.concatenate([src[start - h.shape[1] + 1 : start] if loop else
                          np.zeros(h.shape[1] - 1), src[start : start + n]])  # fmt: skip
    want = np.stack([fftconvolve(pad, hh, mode="valid") for hh in h])
    np.testing.assert_allclose(got, want, atol=1e-10)
    with pytest.raises(ValueError, match="h must"):
        ChunkedFilter(segment, np.zeros((2, 0)))


def test_the_bank_sums_to_one_and_reaches_about_ten_ms():
    r = band_responses(FS, 4096)
    assert r.shape == (8, 2049)
    np.testing.assert_allclose(r.sum(axis=0), 1.0, atol=1e-9)
    assert 200 < band_lead(FS) < 1200  # the 125 Hz band's filter, each way


def test_band_mode_without_frequency_dependence_equals_broadband():
    """Flat walls, no air: every band is the broadband room, and the bank sums to one, so
    the band mode renders the broadband mode's early sound (moving robot, crossfades).
    The energy-preserving crossfade's gain reads the signal's spectrum on the bins of a
    longer FFT (the band RIRs start early), hence the 1e-3 there."""
    sig = np.random.default_rng(1).standard_normal(FS)
    for interpolation, tol in (("linear", 1e-9), ("crossfade", 1e-3)):
        outs = []
        for bands in ("broadband", "octave"):
            eng = SignalEngine(DRY, sig, tail=False, bands=bands, interpolation=interpolation,
                               rng=3)  # fmt: skip
            ys = []
            for k in range(6):
                mics = MICS + [0.05 * k, 0.0, 0.0]
                ys.append(eng.render(k * 0.05, 2400, SRC, 0.2 * k, mics))
            outs.append(np.concatenate(ys))
        assert outs[1].shape == outs[0].shape
        np.testing.assert_allclose(outs[1], outs[0], atol=tol * np.max(np.abs(outs[0])))


def test_band_amplitudes_are_each_band_models():
    br = BandRIRs(RIRModel(MIXED, directivity=Cardioid(0.6)), range(8), np.random.default_rng(0))
    amp, path = br.amplitudes(SRC, 2.0, MICS)
    for k, model in enumerate(br.models):
        a, d = model.early_amplitudes(SRC, 2.0, MICS)
        np.testing.assert_allclose(amp[k], a, rtol=1e-5)  # air: exact, not tabulated
        np.testing.assert_allclose(path, d, rtol=1e-12)
    assert not np.allclose(amp[0], amp[3], rtol=0.05)  # the walls absorb per band


@pytest.mark.parametrize(("signal", "bars"), [(WhiteNoise(), (0.1, 0.1, 0.1)),
                                              (PinkNoise(), (0.3, 0.35, 0.2))],
                         ids=["white", "pink"])  # fmt: skip
def test_band_mode_agrees_with_the_energy_engines(signal, bars):
    """Named materials, air on: expected window energies of the two engines' band modes
    agree (bars: level mean, level max, ILD max, dB; measured -0.02 / 0.03 / 0.05 for
    white noise, -0.11 / 0.19 / 0.09 for pink), the band tails each at their own late
    level; the broadband signal engine, with the walls' absorption averaged over the
    bands, is 0.5-1.8 dB off (the chipboard and the brick reflect the highs)."""
    x = signal.generate(2.0, FS, np.random.default_rng(2))
    power = float(np.mean(x**2))
    octave = SignalEngine(MIXED, x, bands="octave", rng=4)
    broad = SignalEngine(MIXED, x, rng=4)
    energy = EnergyEngine(MIXED, signal_power=power, spectrum=signal_spectrum(signal))
    levels, ilds, gaps = [], [], []
    for k in range(3):
        mics = MICS + [0.6 * k, 0.3 * k, 0.0]
        e_sig = octave.expected_energies(SRC, 0.0, mics)
        e_en = energy.mean_energies(SRC, 0.0, mics)
        levels.append(10 * np.log10(e_sig.mean() / e_en.mean()))
        ilds.append(10 * np.log10(e_sig[1] / e_sig[0]) - 10 * np.log10(e_en[1] / e_en[0]))
        gaps.append(10 * np.log10(e_sig.mean() / broad.expected_energies(SRC, 0.0, mics).mean()))
    assert abs(np.mean(levels)) < bars[0] and np.max(np.abs(levels)) < bars[1], levels
    assert np.max(np.abs(ilds)) < bars[2], ilds
    assert np.mean(gaps) > 0.5 and min(gaps) > 0.3, gaps
    # and what it renders is what it expects
    y = octave.render(0.0, 12 * WINDOW_LENGTH, SRC, 0.0, MICS)
    e = np.mean(y[WINDOW_LENGTH:] ** 2, axis=0)
    np.testing.assert_allclose(10 * np.log10(e / octave.expected_energies(SRC, 0.0, MICS)), 0.0,
                               atol=0.5)  # fmt: skip


def test_bad_band_mode():
    with pytest.raises(ValueError, match="bands"):
        SignalEngine(DRY, np.ones(100), bands="third")


def test_a_scenario_runs_the_signal_engine_in_band_mode():
    from auralservo.experiments.build import ScenarioBuild
    from auralservo.experiments.schema import parse_scenario

    sc = parse_scenario({"engine": "signal", "duration": 0.2,
                         "environment": {"bands": "octave", "air_absorption": False,
                                         "zones": [{"size": [4, 3, 2.5], "materials": 0.5}]},
                         "source": {"signal": {"kind": "pink"}}})  # fmt: skip
    listener = ScenarioBuild(sc).listener()
    listener.reset(np.random.default_rng(0))
    assert listener.engine.bands == "octave"
    assert listener.engine.lead == band_lead(FS)
    left, right = listener.hear(0.0, MICS, SRC, 0.0)
    assert np.isfinite(left) and np.isfinite(right) and left > 0 and right > 0


def test_skipped_bands_keep_the_bank_whole_across_a_zone_change():
    """A 200 Hz sine feeds only the 250 Hz band, whose filter passes 200 Hz only in part:
    the skipped bands' responses go to the simulated one, so that with walls the same in
    every band the band mode renders the broadband mode, here through a zone change."""
    r = band_responses(FS, 2048)
    np.testing.assert_allclose(merged_responses(r, (1, 5)).sum(axis=0), 1.0, atol=1e-9)
    dry = ShoeboxRoom((4.0, 3.0, 2.5), materials=0.6, air_absorption=False, name="dry")
    wet = ShoeboxRoom((4.0, 3.0, 2.5), materials=0.3, air_absorption=False, origin=(4.0, 0.0),
                      name="wet")  # fmt: skip
    env = Environment([dry, wet], crossfade=0.2)
    sine = np.sin(2 * np.pi * 200.0 * np.arange(FS) / FS)
    outs = []
    for bands in ("broadband", "octave"):
        eng = SignalEngine(env, sine, bands=bands, tail=False, interpolation="linear", rng=2)
        ys = []
        for k in range(40):
            x = 3.5 + 0.03 * k  # crosses into the wet zone
            mics = np.array([[x, 1.655, 0.5], [x, 1.345, 0.5]])
            ys.append(eng.render(k * 480 / FS, 480, np.array([4.0, 0.8, 1.2]), 0.0, mics))
        outs.append(np.concatenate(ys))
        assert eng.zone == 1
    assert len(SignalEngine(env, sine, bands="octave", rng=2)._zones[0].bands.bands) == 1
    np.testing.assert_allclose(outs[1], outs[0], atol=1e-9 * np.max(np.abs(outs[0])))
