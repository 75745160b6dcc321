"""The signal-level engine: streaming time-varying convolution, noise floor, zones."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import csd, welch

from auralservo.acoustics.directivity import Cardioid
from auralservo.acoustics.rir import RIRModel
from auralservo.acoustics.rooms import Environment, ShoeboxRoom
from auralservo.acoustics.signal_engine import SignalEngine, noise_power_for_snr

FS = 48000
ROOM = ShoeboxRoom((8.0, 6.0, 3.0), rt60=0.4)
MICS = np.array([[3.0, 3.155, 0.5], [3.0, 2.845, 0.5]])


def _sine(seconds: float = 3.0, f0: float = 200.0) -> np.ndarray:
    return np.sin(2 * np.pi * f0 * np.arange(int(seconds * FS)) / FS)


def _moving_source_output(interpolation: str, block: int = 480, n_blocks: int = 100):
    eng = SignalEngine(ROOM, _sine(), interpolation=interpolation, rng=1)
    ys = []
    for k in range(n_blocks):
        src = np.array([6.0 - 0.01 * k, 1.5 + 0.012 * k, 1.0])  # about 1.5 m/s
        ys.append(eng.render(k * block / FS, block, src, 0.0, MICS))
    return np.concatenate(ys), block


def test_block_boundaries_do_not_click_with_a_moving_source():
    """Sample differences at block boundaries are no larger than inside blocks.

    A 200 Hz sine makes any discontinuity visible: its second difference is
    ~1e-3 of its amplitude, while a hard RIR switch at 1.5 m/s (a delay jump
    of ~1 sample per 10 ms block) produces jumps 50 times larger.
    """
    ratios = {}
    for interp in ("crossfade", "switch"):
        y, block = _moving_source_output(interp)
        for order in (1, 2):
            d = np.diff(y[:, 0], order)
            b = np.arange(1, y.shape[0] // block) * block - 1
            b = np.unique(np.concatenate([b - k for k in range(order)]))
            inside = np.ones(d.size, bool)
            inside[b] = False
            ratios[interp, order] = np.sqrt(np.mean(d[b] ** 2) / np.mean(d[inside] ** 2))
    assert ratios["crossfade", 1] < 1.2, ratios
    assert ratios["crossfade", 2] < 2.0, ratios
    assert ratios["switch", 2] > 10.0, ratios
    assert ratios["switch", 2] > 10 * ratios["crossfade", 2], ratios


def test_same_seed_same_output_different_seed_different():
    sig = np.random.default_rng(0).standard_normal(FS)
    outs = []
    for seed in (5, 5, 6):
        eng = SignalEngine(ROOM, sig, noise_power=1e-3, self_noise_power=1e-4, rng=seed)
        src = np.array([6.0, 4.0, 1.0])
        outs.append(np.concatenate([eng.render(k * 0.05, 2400, src, 0.3, MICS) for k in range(3)]))
    assert outs[0].shape == (7200, 2) and outs[0].dtype == np.float64
    assert np.array_equal(outs[0], outs[1])
    assert not np.allclose(outs[0], outs[2])


def test_steady_state_energy_matches_expected_energy_gains():
    sig = np.random.default_rng(1).standard_normal(4 * FS)
    card = Cardioid(0.5)
    eng = SignalEngine(ROOM, sig, directivity=card, rng=2)
    model = eng.models()[0]
    src = np.array([6.0, 4.2, 1.1])
    e = np.array(
        [np.mean(eng.render(k * 0.05, 2400, src, np.pi, MICS) ** 2, axis=0) for k in range(60)]
    )
    expected = np.mean(sig**2) * model.expected_energy_gains(src, np.pi, MICS)
    np.testing.assert_allclose(10 * np.log10(e.mean(axis=0) / expected), 0.0, atol=0.3)


def test_noise_floor_is_fixed_per_zone_and_never_renormalised():
    silent = np.zeros(FS)
    loud = ShoeboxRoom((8.0, 6.0, 3.0), rt60=0.4, noise_db=-20.0)
    eng = SignalEngine(loud, silent, noise_power=5.0, rng=3)  # zone noise_db wins
    near = eng.render(0.0, 24000, np.array([3.5, 3.0, 0.5]), 0.0, MICS)
    eng2 = SignalEngine(ROOM, silent, noise_power=0.01, rng=3)
    far_mics = MICS + [4.0, 2.0, 0.0]
    far = eng2.render(0.0, 24000, np.array([1.0, 1.0, 0.5]), 0.0, far_mics)
    np.testing.assert_allclose(np.mean(near**2, axis=0), 0.01, rtol=0.05)
    np.testing.assert_allclose(np.mean(far**2, axis=0), 0.01, rtol=0.05)
    # adding the source does not rescale the noise: y = clean + noise exactly
    sig = np.random.default_rng(4).standard_normal(FS)
    clean = SignalEngine(ROOM, sig, rng=9).render(0.0, 4800, np.array([6.0, 4.0, 1.0]), 0.0, MICS)
    noisy = SignalEngine(ROOM, sig, noise_power=0.01, rng=9).render(
        0.0, 4800, np.array([6.0, 4.0, 1.0]), 0.0, MICS
    )
    np.testing.assert_allclose(np.mean((noisy - clean) ** 2, axis=0), 0.01, rtol=0.1)


@pytest.mark.parametrize("coherence", ["diffuse", "independent"])
def test_ambient_noise_coherence(coherence):
    eng = SignalEngine(ROOM, np.zeros(FS), noise_power=1.0, noise_coherence=coherence, rng=4)
    y = np.concatenate(
        [eng.render(k * 0.05, 2400, np.array([6, 4, 1.0]), 0, MICS) for k in range(40)]
    )
    f, s12 = csd(y[:, 0], y[:, 1], fs=FS, nperseg=1024)
    _, s11 = welch(y[:, 0], fs=FS, nperseg=1024)
    _, s22 = welch(y[:, 1], fs=FS, nperseg=1024)
    coh = np.real(s12) / np.sqrt(s11 * s22)
    low = (f > 40) & (f < 250)
    expected = np.mean(np.sinc(2 * f[low] * 0.31 / 343.0)) if coherence == "diffuse" else 0.0
    assert np.mean(coh[low]) == pytest.approx(expected, abs=0.1)
    assert abs(np.mean(coh[f > 3000])) < 0.05
    np.testing.assert_allclose(np.mean(y**2, axis=0), 1.0, rtol=0.05)


def test_noise_power_for_snr_gives_that_snr_at_the_desired_pose():
    sig = np.random.default_rng(5).standard_normal(4 * FS)
    src = np.array([5.0, 3.0, 1.0])
    mics = np.array([[4.2, 3.155, 0.5], [4.2, 2.845, 0.5]])  # 80 cm in front
    p_n = noise_power_for_snr(20.0, ROOM, src, np.pi, mics, signal_power=float(np.mean(sig**2)))
    clean = SignalEngine(ROOM, sig, rng=6)
    noisy = SignalEngine(ROOM, sig, noise_power=p_n, rng=6)
    s = np.concatenate([clean.render(k * 0.05, 2400, src, np.pi, mics) for k in range(30)])
    y = np.concatenate([noisy.render(k * 0.05, 2400, src, np.pi, mics) for k in range(30)])
    snr = 10 * np.log10(np.mean(s**2) / np.mean((y - s) ** 2))
    assert snr == pytest.approx(20.0, abs=0.3)


def test_gain_mismatch_and_self_noise():
    sig = np.random.default_rng(6).standard_normal(FS)
    src = np.array([6.0, 4.0, 1.0])
    ref = SignalEngine(ROOM, sig, rng=7).render(0.0, 4800, src, 0.0, MICS)
    mis = SignalEngine(ROOM, sig, gain_mismatch_db=2.0, rng=7).render(0.0, 4800, src, 0.0, MICS)
    np.testing.assert_allclose(mis[:, 0], ref[:, 0])
    np.testing.assert_allclose(mis[:, 1], ref[:, 1] * 10 ** (2.0 / 20))
    sn = SignalEngine(ROOM, np.zeros(FS), self_noise_power=0.5, rng=8)
    y = sn.render(0.0, 48000, src, 0.0, MICS)
    np.testing.assert_allclose(np.mean(y**2, axis=0), 0.5, rtol=0.05)
    assert abs(np.corrcoef(y.T)[0, 1]) < 0.02


def test_zone_change_crossfades_without_click():
    dry = ShoeboxRoom((5.0, 6.0, 3.0), materials=0.9, name="dry")
    wet = ShoeboxRoom((5.0, 6.0, 3.0), rt60=0.9, origin=(5.0, 0.0), name="wet")
    env = Environment([dry, wet], crossfade=0.2)
    block = 480
    outs = {}
    for fade in (0.2, 0.0):
        env = Environment([dry, wet], crossfade=fade)
        eng = SignalEngine(env, _sine(), rng=2)
        src = np.array([5.0, 1.0, 1.2])  # on the boundary: robot decides the zone
        ys, zones = [], []
        for k in range(60):
            x = 4.0 + 0.03 * k  # crosses x = 5 at k = 34
            mics = np.array([[x, 3.155, 0.5], [x, 2.845, 0.5]])
            ys.append(eng.render(k * block / FS, block, src, 0.0, mics))
            zones.append(eng.zone)
        outs[fade] = np.concatenate(ys)[:, 0]
        assert zones[0] == 0 and zones[-1] == 1
    for fade, y in outs.items():
        d2 = np.abs(np.diff(y, 2))
        ratio = np.max(d2) / np.percentile(d2, 99)
        if fade > 0:
            assert ratio < 3.0, ratio
        else:
            assert ratio > 5.0, ratio  # the hard zone switch is a click
    # the level moves to the wet zone gradually over ~0.2 s (10 ms blocks); the energy
    # shares sin^2(pi w / 2) change at most pi/2 times faster than a linear fade
    env_e = np.sqrt(np.mean(outs[0.2].reshape(-1, block) ** 2, axis=1))
    steps = np.abs(np.diff(20 * np.log10(env_e)))
    assert np.max(steps) < 1.5, np.max(steps)
    assert np.sum(steps > 0.3) >= 8  # spread over many blocks, not one jump
    assert 20 * np.log10(env_e[-1] / env_e[0]) > 3.0, env_e


def test_stream_checks_and_bad_inputs():
    sig = np.random.default_rng(7).standard_normal(FS)
    eng = SignalEngine(ROOM, sig, rng=0)
    src = np.array([6.0, 4.0, 1.0])
    eng.render(0.0, 2400, src, 0.0, MICS)
    assert eng.next_t0 == pytest.approx(0.05)
    with pytest.raises(ValueError, match="does not continue"):
        eng.render(0.2, 2400, src, 0.0, MICS)
    eng.reset()
    eng.render(0.2, 2400, src, 0.0, MICS)
    with pytest.raises(ValueError, match="outside the room"):
        eng.render(0.25, 2400, src, 0.0, MICS + [6.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="mic_xyz"):
        eng.render(0.25, 2400, src, 0.0, MICS[0])
    with pytest.raises(ValueError, match="n_samples"):
        eng.render(0.25, 0, src, 0.0, MICS)
    with pytest.raises(ValueError, match="signal"):
        SignalEngine(ROOM, np.zeros((10, 2)))
    with pytest.raises(ValueError, match="noise_power"):
        SignalEngine(ROOM, sig, noise_power=-1.0)
    with pytest.raises(ValueError, match="interpolation"):
        SignalEngine(ROOM, sig, interpolation="cubic")


def test_unlooped_signal_starts_without_reverberant_tail():
    """With loop=False the first block lacks the tail; the looped default is steady."""
    sig = np.random.default_rng(8).standard_normal(2 * FS)
    src = np.array([6.5, 5.0, 1.0])
    expected = RIRModel(ROOM).expected_energy_gains(src, 0.0, MICS) * np.mean(sig**2)
    first = {}
    for loop in (True, False):
        eng = SignalEngine(ROOM, sig, loop=loop, rng=1)
        first[loop] = np.mean(eng.render(0.0, 2560, src, 0.0, MICS) ** 2, axis=0)
    assert np.all(np.abs(10 * np.log10(first[True] / expected)) < 0.6)
    assert np.all(10 * np.log10(first[False] / expected) < -1.0)
