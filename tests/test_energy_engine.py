"""The energy-domain engine against the signal-level engine, and its own properties."""

from __future__ import annotations

import numpy as np
import pytest

from auralservo.acoustics.directivity import Cardioid
from auralservo.acoustics.energy_engine import EnergyEngine
from auralservo.acoustics.rooms import Environment, ShoeboxRoom, free_field
from auralservo.acoustics.signal_engine import SignalEngine
from auralservo.acoustics.validation import compare_engines

FS = 48000
WIN = 2560
HALF = np.array([[0.0, 0.155, 0.0], [0.0, -0.155, 0.0]])

def test_energy_engine_matches_signal_engine_over_250_random_poses():
    """Mean ILD and E_M differences below 0.5 dB over 250 poses, RT60 0.2-0.9 s.

    Each pose: a fresh stream at a static pose, rendered from a different point of the
    looped white-noise signal (the loop puts the first block in reverberant steady
    state), and the last 2560 samples measured like the feature code does. The spreads
    are compared with the energy engine's own predicted fluctuation, at image order 3 as
    in the scenarios (benchmarks/validate_energy_engine.py prints the figures).
    """
    result = compare_engines(poses_per_room=50, max_order=3, seed=0)
    s, msg = result.summary(), str(result)
    assert result.n_poses >= 200 and s["rt60_min_s"] <= 0.2 and s["rt60_max_s"] >= 0.9
    assert abs(s["ild_mean_diff_db"]) < 0.5, msg
    assert abs(s["energy_mean_diff_db"]) < 0.5, msg
    # finer than the requirement: the residual spread is the window fluctuation itself
    assert abs(s["energy_mean_diff_db"]) < 0.1 and abs(s["ild_mean_diff_db"]) < 0.1, msg
    assert 0.75 < s["ild_std_db"] / s["ild_predicted_std_db"] < 1.33, msg
    assert 0.75 < s["energy_std_db"] / s["energy_predicted_std_db"] < 1.33, msg


@pytest.mark.parametrize(
    "room, src, noise",
    [
        (ShoeboxRoom((8.0, 6.0, 3.0), rt60=0.58), np.array([3.8, 3.5, 1.0]), 0.0),
        (ShoeboxRoom((8.0, 6.0, 3.0), rt60=0.58), np.array([7.0, 5.2, 1.2]), 0.01),
        (free_field(), np.array([4.0, 1.0, 0.5]), 0.0),
    ],
)
def test_window_fluctuation_and_channel_correlation_match_signal_engine(room, src, noise):
    """Coefficient of variation and inter-channel correlation of consecutive windows."""
    sig = np.random.default_rng(2).standard_normal(1 << 18)
    mics = np.array([3.0, 3.0, 0.5]) + HALF
    se = SignalEngine(room, sig, max_order=2, noise_power=noise, rng=3)
    ee = EnergyEngine(room, max_order=2, noise_power=noise, rng=4)
    e = np.array(
        [np.mean(se.render(k * WIN / FS, WIN, src, 0.0, mics) ** 2, axis=0) for k in range(300)]
    )
    st = ee.statistics(src, 0.0, mics)
    cv = e.std(axis=0) / e.mean(axis=0)
    np.testing.assert_allclose(cv, st.cv, rtol=0.2)
    assert np.corrcoef(e.T)[0, 1] == pytest.approx(st.correlation, abs=0.15)
    ild = 10 * np.log10(e[:, 1] / e[:, 0])
    paired = ee.sample(st, 4000)
    assert np.std(ild) == pytest.approx(np.std(10 * np.log10(paired[:, 1] / paired[:, 0])), rel=0.3)


def test_white_noise_direct_path_has_two_bt_degrees_of_freedom():
    """Free field, no noise: CV = 1/sqrt(B T) with B = fs/2, channels nearly fully correlated."""
    ee = EnergyEngine(free_field(), rng=0)
    mics = np.array([0.0, 0.0, 0.5]) + HALF
    st = ee.statistics(np.array([2.0, 0.5, 0.5]), 0.0, mics)
    bt = FS / 2 * WIN / FS
    np.testing.assert_allclose(st.cv, 1 / np.sqrt(bt), rtol=1e-3)
    assert st.correlation > 0.98
    draws = ee.sample(st, 20000)
    np.testing.assert_allclose(draws.mean(axis=0), st.mean, rtol=2e-3)
    np.testing.assert_allclose(draws.std(axis=0) / draws.mean(axis=0), st.cv, rtol=0.05)
    # gamma skewness 2/sqrt(k) is reproduced by the Wilson-Hilferty draw
    x = draws[:, 0] / st.mean[0] - 1
    skew = np.mean(x**3) / np.std(x) ** 3
    assert skew == pytest.approx(2 * st.cv[0], abs=0.03)
    band = EnergyEngine(free_field(), bandwidth=6000.0, rng=0)
    st_b = band.statistics(np.array([2.0, 0.5, 0.5]), 0.0, mics)
    np.testing.assert_allclose(st_b.cv, 1 / np.sqrt(6000.0 * WIN / FS), rtol=1e-3)


def test_free_field_energy_and_ild_follow_inverse_square():
    ee = EnergyEngine(free_field(), rng=0)
    mics = np.array([0.0, 0.0, 0.5]) + HALF  # left at y = +0.155
    for r, ang in [(0.5, 0.3), (1.0, 1.0), (2.0, -0.7), (4.0, 2.0)]:
        src = np.array([r * np.cos(ang), r * np.sin(ang), 0.5])
        e = ee.mean_energies(src, 0.0, mics)
        l2 = np.sum((mics - src) ** 2, axis=1)
        np.testing.assert_allclose(e * l2, 1.0, rtol=0.03)
        ild = 10 * np.log10(e[1] / e[0])
        # the fractional-delay kernel's energy varies by up to 2 % with the sub-sample delay
        assert ild == pytest.approx(10 * np.log10(l2[0] / l2[1]), abs=0.15)


def test_reverberation_flattens_the_ild_with_distance():
    """Paper eq. 25: image sources bias rho towards 1 when the DRR is low."""
    room = ShoeboxRoom((10.0, 8.0, 3.0), rt60=0.8)
    mics = np.array([2.0, 4.0, 0.5]) + HALF
    rev = EnergyEngine(room, rng=0)
    ff = EnergyEngine(free_field(), rng=0)
    ratios = []
    for r in (0.5, 1.0, 2.0, 4.0):
        src = np.array([2.0 + r * np.cos(-0.6), 4.0 + r * np.sin(-0.6), 0.5])
        ild_rev = 10 * np.log10(np.divide(*rev.mean_energies(src, 0.0, mics)[::-1]))
        ild_ff = 10 * np.log10(np.divide(*ff.mean_energies(src, 0.0, mics)[::-1]))
        assert ild_ff > 0 and ild_rev > 0  # source on the right
        ratios.append(ild_rev / ild_ff)
    assert all(b < a for a, b in zip(ratios, ratios[1:], strict=False))
    assert ratios[-1] < 0.5 < ratios[0]


def test_directional_source_scales_direct_term_only():
    room = ShoeboxRoom((8.0, 6.0, 3.0), rt60=0.58)
    mics = np.array([2.0, 3.0, 0.5]) + HALF
    src = np.array([3.0, 3.0, 0.5])  # 1 m: inside the cardioid's critical distance
    omni = EnergyEngine(room, rng=0).mean_energies(src, np.pi, mics)
    card = EnergyEngine(room, directivity=Cardioid(0.5), rng=0)
    toward = card.mean_energies(src, np.pi, mics)
    away = card.mean_energies(src, 0.0, mics)
    assert toward.mean() < omni.mean()  # tail / Q
    assert away.mean() < 0.5 * toward.mean()  # the direct term vanishes behind a cardioid
    tail = card.models()[0].tail_energy()
    assert away.mean() > tail  # early reflections and tail remain


def test_same_seed_same_draws_and_zone_blending_is_continuous():
    a_room = ShoeboxRoom((5.0, 6.0, 3.0), rt60=0.3, noise_db=-30.0)
    b_room = ShoeboxRoom((5.0, 6.0, 3.0), rt60=0.9, origin=(5.0, 0.0), noise_db=-20.0)
    env = Environment([a_room, b_room], crossfade=0.2)
    src = np.array([5.0, 1.0, 1.2])

    def run(seed, fn="energies"):
        ee = EnergyEngine(env, rng=seed)
        out = []
        for k in range(40):
            x = 4.0 + 0.05 * k
            out.append(getattr(ee, fn)(src, 0.0, np.array([x, 3.0, 0.5]) + HALF, t=0.05 * k))
        return np.array(out)

    assert np.array_equal(run(1), run(1))
    assert not np.allclose(run(1), run(2))
    steps = {}
    for name, fade, blend in (("hard", 0.0, 0.0), ("time", 0.2, 0.0), ("space", 0.0, 0.6)):
        env = Environment([a_room, b_room], crossfade=fade, blend=blend)
        mean = run(0, "mean_energies")
        steps[name] = np.abs(np.diff(10 * np.log10(mean.mean(axis=1))))
    # the hard switch puts the whole change in one step; the time fade spreads it over
    # 4 steps, the spatial blend over the 0.6 m either side of the shared wall
    assert np.max(steps["hard"]) > 3.0, steps
    for smooth in ("time", "space"):
        assert np.max(steps[smooth]) < 0.4 * np.max(steps["hard"]), steps
        assert np.sum(steps[smooth]) == pytest.approx(np.sum(steps["hard"]), rel=0.2)


def test_bad_inputs_raise():
    room = ShoeboxRoom((6.0, 5.0, 3.0), rt60=0.4)
    ee = EnergyEngine(room, rng=0)
    mics = np.array([3.0, 2.5, 0.5]) + HALF
    with pytest.raises(ValueError, match="outside the room"):
        ee.energies(np.array([1.0, 1.0, 1.0]), 0.0, mics + [5.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="source_xyz"):
        ee.energies(np.array([np.inf, 1.0, 1.0]), 0.0, mics)
    with pytest.raises(ValueError, match="mic_xyz"):
        ee.energies(np.array([1.0, 1.0, 1.0]), 0.0, mics.T)
    with pytest.raises(ValueError, match="facing"):
        ee.energies(np.array([1.0, 1.0, 1.0]), float("nan"), mics)
    with pytest.raises(ValueError, match="window"):
        EnergyEngine(room, window=1)
    with pytest.raises(ValueError, match="bandwidth"):
        EnergyEngine(room, bandwidth=30000.0)
    with pytest.raises(ValueError, match="signal_power"):
        EnergyEngine(room, signal_power=-1.0)


def test_source_outside_the_zone_agrees_between_engines():
    room = ShoeboxRoom((6.0, 5.0, 3.0), rt60=0.6)
    mics = np.array([0.6, 2.5, 0.5]) + HALF
    src = np.array([-0.8, 3.0, 1.0])  # behind the west wall
    sig = np.random.default_rng(3).standard_normal(1 << 16)
    se = SignalEngine(room, sig, max_order=2, rng=0)
    e_sig = np.mean(
        np.concatenate([se.render(k * 0.05, 2400, src, 0.0, mics) for k in range(30)]) ** 2,
        axis=0,
    )
    e_mod = EnergyEngine(room, max_order=2, signal_power=float(np.mean(sig**2)), rng=0)
    np.testing.assert_allclose(
        10 * np.log10(e_sig / e_mod.mean_energies(src, 0.0, mics)), 0.0, atol=0.3
    )


def test_tail_flag_matches_signal_engine_without_tail():
    room = ShoeboxRoom((6.0, 5.0, 3.0), rt60=0.7)
    mics = np.array([2.0, 2.5, 0.5]) + HALF
    src = np.array([4.5, 3.5, 1.2])
    sig = np.random.default_rng(4).standard_normal(1 << 16)
    se = SignalEngine(room, sig, max_order=2, tail=False, rng=0)
    y = np.concatenate([se.render(k * 0.05, 2400, src, 0.0, mics) for k in range(20)])
    dry = EnergyEngine(room, max_order=2, tail=False, signal_power=float(np.mean(sig**2)), rng=0)
    wet = EnergyEngine(room, max_order=2, signal_power=float(np.mean(sig**2)), rng=0)
    e_dry = dry.mean_energies(src, 0.0, mics)
    np.testing.assert_allclose(10 * np.log10(np.mean(y**2, axis=0) / e_dry), 0.0, atol=0.3)
    assert np.all(wet.mean_energies(src, 0.0, mics) > 1.5 * e_dry)


def test_robot_straddling_a_doorway_between_touching_zones_is_heard_in_both_engines():
    """Zones that share a wall connect: a mic just past the active zone's wall (the other
    mic and the midpoint inside) is heard, with its direct path true, in both engines."""
    from auralservo.acoustics.rooms import Environment, ShoeboxRoom
    from auralservo.acoustics.signal_engine import SignalEngine

    env = Environment([ShoeboxRoom((8.0, 6.0, 3.0), rt60=0.5),
                       ShoeboxRoom((6.0, 2.5, 3.0), rt60=0.6, origin=(8.0, 2.0))])  # fmt: skip
    src = np.array([5.0, 3.2, 0.4])
    mics = np.array([[8.0004, 3.35, 0.4], [7.9996, 3.04, 0.4]])  # one mic in each zone
    energy = EnergyEngine(env, rng=0)
    e = energy.mean_energies(src, 0.0, mics)
    assert np.all(np.isfinite(e)) and np.all(e > 0)
    rng = np.random.default_rng(1)
    signal = SignalEngine(env, rng.standard_normal(48000), rng=2)
    block = signal.render(0.0, 4800, src, 0.0, mics)
    assert np.all(np.isfinite(block))
    measured = np.mean(block[-2560:] ** 2, axis=0)
    # Reflections are heard from rir.MIC_INSET inside the walls, so the wall image of a
    # mic in the doorway does not arrive with the direct sound and double it.
    assert np.all(np.abs(10 * np.log10(measured / e)) < 1.0)


def test_source_down_a_corridor_fades_in_both_engines_alike():
    """A source in the next zone feeds the listener's zone through the door: the energy
    falls as it moves away, and the two engines agree on it."""
    from auralservo.acoustics.signal_engine import SignalEngine

    env = Environment([ShoeboxRoom((8.0, 6.0, 3.0), rt60=0.5),
                       ShoeboxRoom((12.0, 1.6, 2.7), rt60=0.6, origin=(8.0, 2.5))],
                      blend=0.0)  # fmt: skip
    mics = np.array([[6.0, 3.45, 0.4], [6.0, 3.14, 0.4]])  # deep in the room
    means, measured = [], []
    for x in (9.0, 12.0, 18.0):
        src = np.array([x, 3.3, 0.4])  # in the corridor
        means.append(EnergyEngine(env, rng=0).mean_energies(src, np.pi, mics).mean())
        engine = SignalEngine(env, np.random.default_rng(3).standard_normal(96000), rng=4)
        block = np.vstack([engine.render(0.1 * k, 4800, src, np.pi, mics) for k in range(10)])
        measured.append(np.mean(block[-24000:] ** 2))
    assert means[0] > 2 * means[1] > 4 * means[2]
    assert np.allclose(10 * np.log10(np.array(measured) / means), 0.0, atol=1.0)


@pytest.mark.parametrize("x", [7.85, 8.0, 8.15])
def test_engines_agree_where_touching_zones_blend(x):
    """In a doorway both zones carry weight: the signal engine renders the direct sound
    once and blends the zones' reflections and tails incoherently, by the same energy
    shares as the energy engine."""
    env = Environment([ShoeboxRoom((8.0, 6.0, 3.0), rt60=0.4),
                       ShoeboxRoom((6.0, 4.0, 3.0), rt60=0.9, origin=(8.0, 1.0))],
                      blend=0.6)  # fmt: skip
    mics = np.array([[x, 3.155, 0.4], [x, 2.845, 0.4]])
    weights = env.zone_weights(mics.mean(axis=0)[:2], (5.0, 3.0))
    assert np.all(weights > 0.1)  # both zones heard
    src = np.array([5.0, 2.5, 0.4])
    expected = EnergyEngine(env, rng=0).mean_energies(src, 0.0, mics)
    engine = SignalEngine(env, np.random.default_rng(5).standard_normal(1 << 17), rng=6)
    y = np.vstack([engine.render(0.05 * k, 2400, src, 0.0, mics) for k in range(40)])
    measured = np.mean(y[2400:] ** 2, axis=0)
    assert np.allclose(10 * np.log10(measured / expected), 0.0, atol=0.5)
