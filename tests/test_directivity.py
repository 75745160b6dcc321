"""Tests for auralservo.acoustics.directivity."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import quad

from auralservo.acoustics.directivity import (
    Cardioid,
    Directivity,
    Loudspeaker,
    Omnidirectional,
    critical_distance,
    emission_gain,
    heading_vector,
    make_directivity,
)


def fibonacci_sphere(n: int) -> np.ndarray:
    """n nearly uniform unit vectors (equal-area spiral)."""
    k = np.arange(n) + 0.5
    z = 1 - 2 * k / n
    phi = k * math.pi * (3 - math.sqrt(5))
    r = np.sqrt(1 - z**2)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def test_omni_gain_is_one_everywhere_and_q_is_one() -> None:
    d = Omnidirectional()
    np.testing.assert_array_equal(d.gain(np.linspace(-1, 1, 7)), np.ones(7))
    assert d.gain(0.3).shape == ()
    assert d.directivity_factor == 1.0


@pytest.mark.parametrize(
    ("p", "q_expected"),
    [(1.0, 1.0), (0.5, 3.0), (0.25, 4.0), (0.0, 3.0), (0.366, 3.73)],
)
def test_first_order_q_matches_known_values_and_quadrature(p: float, q_expected: float) -> None:
    d = Cardioid(p)
    assert d.directivity_factor == pytest.approx(q_expected, rel=2e-3)
    # Q = 1 / mean over the sphere of gain^2; with u = cos uniform on [-1, 1]
    null = [-p / (1 - p)] if p < 0.5 else None  # kink of |.| inside [-1, 1]
    mean_sq, _ = quad(lambda u: float(d.gain(u)) ** 2 / 2, -1, 1, points=null)
    assert d.directivity_factor == pytest.approx(1 / mean_sq, rel=1e-10)


@pytest.mark.parametrize("d", [Omnidirectional(), Cardioid(0.5), Cardioid(0.2), Loudspeaker()])
def test_q_agrees_with_a_sphere_average_of_emission_gains(d: Directivity) -> None:
    # independent of the closed form: average emission_gain^2 over a sphere of targets
    targets = fibonacci_sphere(20000) * 2.0 + np.array([1.0, -1.0, 0.5])
    g = emission_gain(d, [1.0, -1.0, 0.5], [0.3, 0.4, 0.0], targets)
    assert 1 / np.mean(g**2) == pytest.approx(d.directivity_factor, rel=1e-3)


def test_cardioid_special_angles() -> None:
    d = Cardioid(0.5)
    assert float(d.gain(1.0)) == 1.0
    assert float(d.gain(0.0)) == pytest.approx(0.5)
    assert float(d.gain(-1.0)) == pytest.approx(0.0)
    hyper = Cardioid(0.25)
    # rear lobe magnitude |2p - 1| = 0.5, null at cos = -p / (1 - p) = -1/3
    assert float(hyper.gain(-1.0)) == pytest.approx(0.5)
    assert float(hyper.gain(-1 / 3)) == pytest.approx(0.0, abs=1e-15)
    spk = Loudspeaker()
    assert spk.p == 0.6
    assert 20 * math.log10(float(spk.gain(-1.0))) == pytest.approx(-14.0, abs=0.1)
    assert 1.0 < spk.directivity_factor < 3.0


@settings(max_examples=100, deadline=None)
@given(
    p=st.floats(min_value=0.0, max_value=1.0),
    c=st.floats(min_value=-1.0, max_value=1.0),
)
def test_first_order_gain_is_in_unit_interval_and_maximal_on_axis(p: float, c: float) -> None:
    d = Cardioid(p)
    g = float(d.gain(c))
    assert 0.0 <= g <= 1.0 + 1e-15
    assert g <= float(d.gain(1.0)) + 1e-15
    assert float(d.gain(1.0)) == pytest.approx(1.0)
    assert float(d.power_gain(c)) == pytest.approx(g**2)


def test_gain_clips_rounding_overshoot_and_rejects_nan() -> None:
    d = Cardioid(0.5)
    assert float(d.gain(1.0 + 1e-12)) == 1.0
    with pytest.raises(ValueError, match="finite"):
        d.gain(np.array([0.0, np.nan]))


@pytest.mark.parametrize("p", [-0.1, 1.5, math.nan, "0.5", True])
def test_invalid_p_is_rejected(p) -> None:
    with pytest.raises(ValueError, match="p"):
        Cardioid(p)


def test_heading_vector() -> None:
    np.testing.assert_allclose(heading_vector(math.pi / 2), [0.0, 1.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(heading_vector(math.pi, dim=2), [-1.0, 0.0], atol=1e-15)
    assert heading_vector(np.zeros((4, 3))).shape == (4, 3, 3)
    with pytest.raises(ValueError, match="dim"):
        heading_vector(0.0, dim=4)


def test_emission_gain_in_the_horizontal_plane() -> None:
    d = Cardioid(0.5)
    src = np.array([1.0, 2.0])
    targets = src + np.array([[1.0, 0.0], [0.0, 3.0], [-2.0, 0.0], [1.0, 1.0]])
    # facing +x (heading 0): ahead, left, behind, 45 degrees
    g = emission_gain(d, src, 0.0, targets)
    np.testing.assert_allclose(g, [1.0, 0.5, 0.0, 0.5 + 0.5 * math.sqrt(0.5)], atol=1e-12)
    # heading pi/2 (facing +y) and the equivalent unnormalised vector
    g_h = emission_gain(d, src, math.pi / 2, targets)
    g_v = emission_gain(d, src, [0.0, 5.0], targets)
    np.testing.assert_allclose(g_h, [0.5, 1.0, 0.5, 0.5 + 0.5 * math.sqrt(0.5)], atol=1e-12)
    np.testing.assert_allclose(g_h, g_v, atol=1e-12)


def test_emission_gain_3d_with_elevation_and_2d_facing() -> None:
    d = Cardioid(0.5)
    src = [0.0, 0.0, 1.0]
    targets = np.array([[1.0, 0.0, 1.0], [0.0, 0.0, 3.0], [1.0, 0.0, 2.0]])
    g = emission_gain(d, src, [1.0, 0.0], targets)  # 2-D facing gets z = 0
    np.testing.assert_allclose(g, [1.0, 0.5, 0.5 + 0.5 * math.cos(math.pi / 4)], atol=1e-12)


def test_emission_gain_coincident_target_gets_on_axis_gain() -> None:
    g = emission_gain(Cardioid(0.5), [1.0, 1.0], math.pi, [[1.0, 1.0], [2.0, 1.0]])
    np.testing.assert_allclose(g, [1.0, 0.0], atol=1e-12)


def test_emission_gain_broadcasts_over_image_sources_like_a_loop() -> None:
    rng = np.random.default_rng(0)
    d = Cardioid(0.3)
    m, n = 50, 40
    sources = rng.uniform(-5, 5, (m, 3))
    facings = rng.normal(size=(m, 3))
    targets = rng.uniform(-5, 5, (n, 3))
    g = emission_gain(d, sources[:, None, :], facings[:, None, :], targets)
    assert g.shape == (m, n)
    for i in range(0, m, 7):
        for j in range(0, n, 5):
            v = targets[j] - sources[i]
            c = v @ facings[i] / (np.linalg.norm(v) * np.linalg.norm(facings[i]))
            assert g[i, j] == pytest.approx(abs(0.3 + 0.7 * c), abs=1e-12)
    # one source per target (paired), shape (n,)
    paired = emission_gain(d, sources[:n], facings[:n], targets)
    np.testing.assert_allclose(paired, np.diagonal(g[:n]), atol=1e-12)


@pytest.mark.parametrize(
    ("src", "facing", "targets", "match"),
    [
        ([0.0, 0.0], [0.0, 0.0], [[1.0, 0.0]], "non-zero"),
        ([0.0, 0.0], 0.0, [[1.0, 0.0, 0.0]], "dimensions differ"),
        ([0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0], [[1.0, 0.0, 0.0]], "facing"),
        ([0.0], 0.0, [[1.0]], "last dimension"),
        ([0.0, np.nan], 0.0, [[1.0, 0.0]], "finite"),
        ([0.0, 0.0], [np.inf, 0.0], [[1.0, 0.0]], "finite"),
    ],
)
def test_emission_gain_rejects_bad_inputs(src, facing, targets, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        emission_gain(Cardioid(), src, facing, targets)


def test_critical_distance_formula() -> None:
    # 8 x 6 x 3 m room, RT60 0.58 s, omni: 0.057 sqrt(144 / 0.58) = 0.898 m
    assert critical_distance(144.0, 0.58) == pytest.approx(0.057 * math.sqrt(144 / 0.58))
    rc_card = critical_distance(144.0, 0.58, Cardioid(0.5).directivity_factor)
    assert rc_card == pytest.approx(math.sqrt(3) * critical_distance(144.0, 0.58))
    with pytest.raises(ValueError, match="rt60"):
        critical_distance(144.0, 0.0)


def test_make_directivity() -> None:
    assert make_directivity("omni") == Omnidirectional()
    assert make_directivity("cardioid", p=0.25) == Cardioid(0.25)
    assert make_directivity("CARDIOID") == Cardioid(0.5)
    assert make_directivity("loudspeaker") == Loudspeaker()
    with pytest.raises(ValueError, match=r"'dipole'.*cardioid, loudspeaker, omni"):
        make_directivity("dipole")
    with pytest.raises(ValueError, match=r"'order'.*valid parameters: p"):
        make_directivity("cardioid", order=2)
    with pytest.raises(ValueError, match=r"'p'.*\(none\)"):
        make_directivity("omni", p=0.5)
    with pytest.raises(ValueError, match="p must be in"):
        make_directivity("cardioid", p=2.0)
