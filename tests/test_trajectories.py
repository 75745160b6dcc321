"""Tests for auralservo.simulation.trajectories"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from auralservo.simulation.trajectories import (
    Circle,
    Scripted,
    Static,
    Trajectory,
    Waypoints,
    Wobble,
    make_trajectory,
    wrap_angle,
)


def distance_to_polyline(p: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Distance from points p (n, 2) to the polyline pts (k, 2)."""
    a, b = pts[:-1], pts[1:]
    ab = b - a
    ap = p[:, None, :] - a[None]
    u = np.clip(np.sum(ap * ab, -1) / np.maximum(np.sum(ab * ab, -1), 1e-300), 0, 1)
    closest = a[None] + u[..., None] * ab[None]
    return np.min(np.linalg.norm(p[:, None, :] - closest, axis=-1), axis=1)


coord = st.floats(min_value=-5.0, max_value=5.0, allow_nan=False)
polylines = st.lists(st.tuples(coord, coord), min_size=2, max_size=6).map(np.array)


def test_wrap_angle() -> None:
    assert wrap_angle(math.pi) == pytest.approx(-math.pi)
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    np.testing.assert_allclose(wrap_angle(np.array([0.0, -7.0])), [0.0, -7.0 + 2 * math.pi])


# --- Static -------------------------------------------------------------------


def test_static_shapes_and_values() -> None:
    s = Static((1.0, -2.0), heading=3 * math.pi)
    np.testing.assert_array_equal(s.position(0.7), [1.0, -2.0])
    assert s.position(np.zeros((4, 3))).shape == (4, 3, 2)
    assert isinstance(s.heading(1.0), float)
    assert s.heading(1.0) == pytest.approx(-math.pi)
    assert s.heading(np.arange(3)).shape == (3,)
    np.testing.assert_array_equal(s.velocity(np.arange(5)), np.zeros((5, 2)))
    assert isinstance(s, Trajectory)


@pytest.mark.parametrize("pos", [(1.0,), (0.0, math.nan), "ab", (1.0, 2.0, 3.0)])
def test_static_rejects_bad_position(pos) -> None:
    with pytest.raises(ValueError, match="position"):
        Static(pos)


# --- Waypoints ----------------------------------------------------------------


def test_waypoints_known_positions_headings_and_velocities() -> None:
    w = Waypoints([[0, 0], [2, 0], [2, 1]], speed=0.5)
    assert w.length == pytest.approx(3.0) and w.duration == pytest.approx(6.0)
    t = np.array([-1.0, 0.0, 2.0, 4.0, 5.0, 6.0, 100.0])
    np.testing.assert_allclose(
        w.position(t), [[0, 0], [0, 0], [1, 0], [2, 0], [2, 0.5], [2, 1], [2, 1]], atol=1e-12
    )
    np.testing.assert_allclose(
        w.heading(t), [0, 0, 0, math.pi / 2, math.pi / 2, math.pi / 2, math.pi / 2]
    )
    np.testing.assert_allclose(
        w.velocity(np.array([-1.0, 1.0, 5.0, 7.0])), [[0, 0], [0.5, 0], [0, 0.5], [0, 0]]
    )


def test_waypoints_start_time_fixed_heading_and_loop() -> None:
    w = Waypoints([[0, 0], [1, 0]], speed=1.0, start_time=2.0, face_motion=False, heading=1.0)
    np.testing.assert_allclose(w.position([1.0, 2.5, 10.0]), [[0, 0], [0.5, 0], [1, 0]])
    np.testing.assert_allclose(w.heading([0.0, 2.5]), [1.0, 1.0])
    loop = Waypoints([[0, 0], [1, 0], [1, 1]], speed=1.0, loop=True)
    assert loop.length == pytest.approx(2 + math.sqrt(2))  # closing segment added
    t = np.linspace(0, 3, 13)
    np.testing.assert_allclose(loop.position(t + loop.duration), loop.position(t), atol=1e-9)
    np.testing.assert_allclose(loop.position(2 + math.sqrt(2) / 2), [0.5, 0.5], atol=1e-12)
    assert loop.heading(3.0) == pytest.approx(-3 * math.pi / 4)
    assert np.linalg.norm(loop.velocity(50.0)) == pytest.approx(1.0)


def test_waypoints_single_point_and_duplicates() -> None:
    one = Waypoints([[1, 2]], speed=1.0)
    np.testing.assert_array_equal(one.position(np.arange(3.0)), [[1, 2]] * 3)
    np.testing.assert_array_equal(one.velocity(1.0), [0.0, 0.0])
    dup = Waypoints([[0, 0], [0, 0], [1, 0], [1, 0], [1, 1]], speed=1.0)
    assert dup.points.shape == (3, 2)
    assert dup.heading(1.5) == pytest.approx(math.pi / 2)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"points": [[0, 0], [1, 0]], "speed": 0.0}, "speed"),
        ({"points": [[0, 0], [1, 0]], "speed": math.inf}, "speed"),
        ({"points": [[0, 0], [1, math.nan]], "speed": 1.0}, "finite"),
        ({"points": [0, 1, 2], "speed": 1.0}, "shape"),
        ({"points": [], "speed": 1.0}, "shape"),
        ({"points": [[0, 0], [1, 0]], "speed": 1.0, "heading": 1.0}, "face_motion"),
        ({"points": [[0, 0], [1, 0]], "speed": 1.0, "start_time": math.nan}, "start_time"),
    ],
)
def test_waypoints_rejects_bad_inputs(kwargs, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        Waypoints(**kwargs)


@settings(max_examples=60, deadline=None)
@given(
    pts=polylines,
    speed=st.floats(min_value=0.05, max_value=3.0),
    loop=st.booleans(),
    ts=st.lists(st.floats(min_value=-2.0, max_value=60.0), min_size=2, max_size=20),
)
def test_waypoints_stays_on_polyline_and_respects_speed(pts, speed, loop, ts) -> None:
    w = Waypoints(pts, speed=speed, loop=loop)
    path = np.vstack([pts, pts[:1]]) if loop else pts
    t = np.sort(np.array(ts))
    p = w.position(t)
    assert p.shape == (t.size, 2)
    assert np.all(distance_to_polyline(p, path) < 1e-8)  # points within 1 nm are merged
    # never faster than speed (straight-line distance <= arc length)
    step = np.linalg.norm(np.diff(p, axis=0), axis=1)
    assert np.all(step <= speed * np.diff(t) + 1e-9)
    # velocity magnitude is speed while moving, 0 when waiting or finished
    v = np.linalg.norm(w.velocity(t), axis=1)
    if w.length > 0:
        s = speed * t  # arc length, computed as the model does (t = -5e-324 gives s = -0.0)
        moving = (s >= 0) & ((s < w.length) | loop)
        np.testing.assert_allclose(v[moving], speed, rtol=1e-12)
        np.testing.assert_allclose(v[~moving], 0.0)
    if not loop:
        np.testing.assert_allclose(w.position(w.duration + 1.0), pts[-1], atol=1e-8)


@settings(max_examples=40, deadline=None)
@given(
    pts=polylines,
    speed=st.floats(min_value=0.1, max_value=3.0),
    frac=st.floats(min_value=0.0, max_value=1.0),
)
def test_waypoints_arc_length_matches_elapsed_time(pts, speed, frac) -> None:
    w = Waypoints(pts, speed=speed)
    assume(w.length > 1e-3)
    # sample densely up to t and sum chord lengths: equals speed * t on a polyline
    t_end = frac * w.duration
    t = np.linspace(0.0, t_end, 2001)
    travelled = np.sum(np.linalg.norm(np.diff(w.position(t), axis=0), axis=1))
    # chords cut at most one corner per vertex: error <= (vertices) * 2 * ds
    ds = speed * t_end / 2000
    assert travelled == pytest.approx(speed * t_end, abs=2 * len(pts) * ds + 1e-9)


def test_waypoints_finite_difference_velocity_matches_analytic() -> None:
    w = Waypoints([[0, 0], [3, 4], [3, -1]], speed=1.3)
    t = np.array([0.5, 2.0, 5.0, 7.0])
    fd = (w.position(t + 1e-6) - w.position(t - 1e-6)) / 2e-6
    np.testing.assert_allclose(w.velocity(t), fd, atol=1e-6)


# --- Circle -------------------------------------------------------------------


@pytest.mark.parametrize("clockwise", [False, True])
def test_circle_radius_speed_and_tangent_heading(clockwise: bool) -> None:
    c = Circle((1.0, -1.0), radius=2.0, speed=0.8, phase=0.3, clockwise=clockwise)
    t = np.linspace(0, 20, 101)
    p = c.position(t)
    np.testing.assert_allclose(np.linalg.norm(p - [1.0, -1.0], axis=1), 2.0)
    v = c.velocity(t)
    np.testing.assert_allclose(np.linalg.norm(v, axis=1), 0.8)
    h = c.heading(t)
    np.testing.assert_allclose(np.stack([np.cos(h), np.sin(h)], 1) * 0.8, v, atol=1e-12)
    # direction of rotation: z of (p - c) x v is positive for CCW
    r = p - [1.0, -1.0]
    cross = r[:, 0] * v[:, 1] - r[:, 1] * v[:, 0]
    assert np.all(cross < 0) if clockwise else np.all(cross > 0)
    np.testing.assert_allclose(c.position(0.0), [1 + 2 * math.cos(0.3), -1 + 2 * math.sin(0.3)])


def test_circle_rejects_bad_radius() -> None:
    with pytest.raises(ValueError, match="radius"):
        Circle((0, 0), radius=0.0, speed=1.0)
    with pytest.raises(ValueError, match="speed"):
        Circle((0, 0), radius=1.0, speed=-1.0)


# --- Scripted -----------------------------------------------------------------


def test_scripted_scalar_array_and_vectorized() -> None:
    s = Scripted(lambda t: (math.cos(t), math.sin(t)), lambda t: t + math.pi / 2)
    np.testing.assert_allclose(s.position(0.0), [1.0, 0.0])
    assert s.position(np.zeros((2, 3))).shape == (2, 3, 2)
    assert s.heading(0.0) == pytest.approx(math.pi / 2)
    np.testing.assert_allclose(s.velocity(0.0), [0.0, 1.0], atol=1e-8)
    vec = Scripted(lambda t: np.stack([t, 2 * t], axis=-1), vectorized=True)
    np.testing.assert_allclose(vec.position(np.arange(3.0)), [[0, 0], [1, 2], [2, 4]])
    assert vec.heading(np.arange(3.0)).shape == (3,)
    assert vec.heading(1.0) == 0.0


def test_scripted_rejects_bad_functions_and_outputs() -> None:
    with pytest.raises(ValueError, match="callable"):
        Scripted(3.0)  # type: ignore[arg-type]
    bad = Scripted(lambda t: (t, t, t))
    with pytest.raises(ValueError, match=r"shape \(3,\)"):
        bad.position(1.0)
    wrong_layout = Scripted(lambda t: np.array([t, t]), vectorized=True)
    with pytest.raises(ValueError, match="expected"):
        wrong_layout.position(np.arange(5.0))  # returns (2, 5), not (5, 2)
    with pytest.raises(ValueError, match="non-finite"):
        Scripted(lambda t: (math.nan, 0.0)).position(0.0)


# --- Wobble -------------------------------------------------------------------


def test_wobble_heading_oscillation() -> None:
    base = Waypoints([[0, 0], [10, 0]], speed=1.0)
    w = Wobble(base, amplitude=0.3, rate_hz=2.0, phase=0.1)
    t = np.linspace(0, 2, 41)
    np.testing.assert_allclose(w.heading(t), 0.3 * np.sin(4 * math.pi * t + 0.1), atol=1e-12)
    np.testing.assert_array_equal(w.position(t), base.position(t))
    np.testing.assert_array_equal(w.velocity(t), base.velocity(t))


def test_wobble_position_jitter_is_seeded_smooth_and_sized() -> None:
    base = Static((1.0, 1.0), heading=2.0)
    a = Wobble(base, jitter=0.05, jitter_rate_hz=0.5, seed=3)
    b = Wobble(base, jitter=0.05, jitter_rate_hz=0.5, seed=3)
    c = Wobble(base, jitter=0.05, jitter_rate_hz=0.5, seed=4)
    t = np.linspace(0, 200, 4001)
    pa = a.position(t)
    np.testing.assert_array_equal(pa, b.position(t))
    assert not np.allclose(pa, c.position(t))
    # a pure function of t: query order does not matter
    np.testing.assert_array_equal(a.position(t[::-1]), pa[::-1])
    off = pa - [1.0, 1.0]
    # sum of 8 sinusoids, amplitude 0.05 sqrt(2/8): bounded and std ~ 0.05 over a long window
    assert np.max(np.abs(off)) <= 8 * 0.05 * math.sqrt(2 / 8) + 1e-12
    np.testing.assert_allclose(np.std(off, axis=0), 0.05, rtol=0.35)
    fd = (a.position(t + 1e-6) - a.position(t - 1e-6)) / 2e-6
    np.testing.assert_allclose(a.velocity(t), fd, atol=1e-6)
    assert np.max(np.linalg.norm(a.velocity(t), axis=1)) < 2 * math.pi * 0.5 * 0.4
    assert a.heading(1.0) == pytest.approx(2.0)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"amplitude": -0.1}, "amplitude"),
        ({"rate_hz": math.nan}, "rate_hz"),
        ({"jitter": -1.0}, "jitter"),
        ({"jitter": 0.1, "jitter_rate_hz": 0.0}, "jitter_rate_hz"),
    ],
)
def test_wobble_rejects_bad_parameters(kwargs, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        Wobble(Static((0, 0)), **kwargs)
    with pytest.raises(ValueError, match="Trajectory"):
        Wobble(object())  # type: ignore[arg-type]


# --- factory ------------------------------------------------------------------


def test_make_trajectory_builds_each_kind() -> None:
    s = make_trajectory("static", position=[1, 2], heading=0.5)
    np.testing.assert_array_equal(s.position(0.0), [1, 2])
    w = make_trajectory("waypoints", points=[[0, 0], [1, 0]], speed=0.5, loop=True)
    assert isinstance(w, Waypoints) and w.loop
    line = make_trajectory("line", start=[0, 0], end=[0, 2], speed=1.0)
    np.testing.assert_allclose(line.position([1.0, 5.0]), [[0, 1], [0, 2]])
    c = make_trajectory("circle", center=[0, 0], radius=1.0, speed=1.0)
    assert isinstance(c, Circle)
    c2 = make_trajectory("circle", centre=[0, 0], radius=1.0, speed=1.0)
    np.testing.assert_allclose(c.position(1.0), c2.position(1.0))
    wob = make_trajectory(
        "wobble",
        base={"kind": "line", "start": [0, 0], "end": [3, 0], "speed": 1.0},
        amplitude=0.2,
        rate_hz=1.0,
    )
    assert wob.heading(0.25) == pytest.approx(0.2)


@pytest.mark.parametrize(
    ("kind", "params", "match"),
    [
        ("spiral", {}, r"'spiral'.*circle, line, static, waypoints, wobble"),
        ("static", {"pos": [0, 0]}, r"'pos'.*valid parameters: position"),
        ("circle", {"centre": [0, 0], "radius": 1.0}, "missing.*'speed'"),
        ("line", {"start": [0, 0], "end": [1, 1], "speed": -1.0}, "speed"),
        ("circle", {"centre": [0, 0], "center": [0, 0], "radius": 1.0, "speed": 1.0}, "not both"),
        ("wobble", {"base": {"position": [0, 0]}}, "kind"),
        ("line", {"start": [0, 0, 0], "end": [1, 1], "speed": 1.0}, "start"),
    ],
)
def test_make_trajectory_errors_name_the_problem(kind, params, match) -> None:
    with pytest.raises(ValueError, match=match):
        make_trajectory(kind, **params)
