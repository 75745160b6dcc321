"""Rooms, environments and the zone crossfader."""

from __future__ import annotations

import math

import numpy as np
import pyroomacoustics as pra
import pytest

from auralservo.acoustics.rooms import WALLS, Environment, ShoeboxRoom, ZoneFader, free_field


def test_rt60_room_calibrates_absorption_to_its_image_models_decay():
    """The absorption is not inverse Sabine's (with which the image model decays at
    0.73 s without air) but the one whose image model's T30 is the target; the order is
    still pyroomacoustics' full order."""
    room = ShoeboxRoom((8.0, 6.0, 3.0), rt60=0.58)
    alpha, order = pra.inverse_sabine(0.58, [8.0, 6.0, 3.0])
    assert room.sabine_absorption == pytest.approx(alpha)
    assert room.full_order == order == 74
    assert room.model_rt60 == pytest.approx(0.58, rel=0.01)
    dry = ShoeboxRoom((8.0, 6.0, 3.0), rt60=0.58, air_absorption=False)
    assert dry.model_rt60 == pytest.approx(0.58, rel=0.01)
    # without air the walls must absorb more than Sabine says; with air, about as much
    assert dry.wall_absorption[0] > 1.15 * alpha
    assert room.wall_absorption[0] < dry.wall_absorption[0]
    cal = room.calibration
    assert cal["rt60_target_s"] == 0.58 and cal["air_absorption"] is True
    assert cal["absorption"] == pytest.approx(room.wall_absorption[0])
    assert room.volume == pytest.approx(144.0)
    assert room.surface == pytest.approx(180.0)


def test_materials_room_sabine_rt60_and_named_material():
    absorbing = ShoeboxRoom((5.0, 4.0, 3.0), materials=0.3)
    expected = 24 * math.log(10) * 60.0 / (343.0 * 94.0 * 0.3)
    assert absorbing.sabine_rt60 == pytest.approx(expected, rel=1e-6)
    mats = dict.fromkeys(WALLS, 0.1)
    mats["floor"] = "carpet_cotton"
    named = ShoeboxRoom((5.0, 4.0, 3.0), materials=mats)
    coeffs = pra.Material("carpet_cotton").energy_absorption["coeffs"]
    assert named.wall_absorption[4] == pytest.approx(float(np.mean(coeffs)))
    assert named.wall_absorption[0] == pytest.approx(0.1)
    assert named.full_order > 0
    hash(named)  # frozen and hashable even with a materials mapping


def test_critical_distance_formula():
    room = ShoeboxRoom((8.0, 6.0, 3.0), rt60=0.58)
    assert room.critical_distance() == pytest.approx(0.057 * math.sqrt(144.0 / 0.58))
    assert room.critical_distance(Q=3.0) == pytest.approx(0.057 * math.sqrt(3 * 144.0 / 0.58))
    assert room.critical_distance(q=3.0) == room.critical_distance(3.0)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(size=(8.0, 6.0), rt60=0.5), "size"),
        (dict(size=(8.0, -6.0, 3.0), rt60=0.5), "size"),
        (dict(size=(8.0, math.inf, 3.0), rt60=0.5), "size"),
        (dict(size=(8.0, 6.0, 3.0), rt60=0.0), "rt60"),
        (dict(size=(8.0, 6.0, 3.0), rt60=math.nan), "rt60"),
        (dict(size=(8.0, 6.0, 3.0)), "exactly one"),
        (dict(size=(8.0, 6.0, 3.0), rt60=0.5, materials=0.2), "exactly one"),
        (dict(size=(8.0, 6.0, 3.0), materials=1.5), "absorption"),
        (dict(size=(8.0, 6.0, 3.0), materials={"floor": 0.2}), "keys"),
        (dict(size=(8.0, 6.0, 3.0), materials="no_such_material"), "unknown"),
        (dict(size=(8.0, 6.0, 3.0), rt60=0.01), "too short"),
        (dict(size=(8.0, 6.0, 3.0), rt60=0.5, origin=(0.0, math.nan)), "origin"),
    ],
)
def test_invalid_rooms_raise_value_error_naming_the_parameter(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ShoeboxRoom(**kwargs)


def test_contains_uses_world_coordinates_with_origin():
    room = ShoeboxRoom((4.0, 3.0, 2.5), rt60=0.4, origin=(10.0, -2.0))
    assert room.contains((11.0, 0.0))
    assert not room.contains((1.0, 0.0))
    assert room.contains((13.9, 0.9, 2.4))
    assert not room.contains((13.9, 0.9, 2.6))
    assert not room.contains((10.1, 0.0), margin=0.2)
    pts = np.array([[11.0, 0.0], [9.0, 0.0]])
    assert room.contains(pts).tolist() == [True, False]
    with pytest.raises(ValueError, match="finite"):
        room.contains((math.nan, 0.0))


def test_free_field_is_anechoic():
    ff = free_field()
    assert ff.is_anechoic
    assert ff.full_order == 0
    assert ff.sabine_rt60 == 0.0
    assert math.isinf(ff.critical_distance())
    assert ff.contains((0.0, 0.0, 1.0))


def test_zone_for_prefers_both_then_robot_then_nearest():
    a = ShoeboxRoom((6.0, 5.0, 3.0), rt60=0.5, name="a")
    corridor = ShoeboxRoom((10.0, 2.0, 3.0), rt60=0.7, origin=(5.0, 1.0), name="corridor")
    b = ShoeboxRoom((6.0, 5.0, 3.0), rt60=0.9, origin=(14.0, 0.0), name="b")
    env = Environment([a, corridor, b], crossfade=0.2)
    # both in a (a also overlaps the corridor at x in [5, 6])
    assert env.zone_for((2.0, 2.0), (3.0, 3.0)) == 0
    # robot in the overlap, source in the corridor only: the corridor holds both
    assert env.zone_for((5.5, 2.0), (9.0, 2.0)) == 1
    # robot in b, source in a: none holds both, robot's zone wins
    assert env.zone_for((16.0, 2.0), (2.0, 2.0)) == 2
    # robot outside every zone: nearest zone
    assert env.zone_for((10.0, -3.0), (2.0, 2.0)) == 1
    assert env.zone_for((30.0, 2.0), (2.0, 2.0)) == 2
    assert len(Environment(a)) == 1
    with pytest.raises(ValueError, match="crossfade"):
        Environment([a], crossfade=-1.0)
    with pytest.raises(ValueError, match="zones"):
        Environment([])


def test_zone_fader_ramps_linearly_and_sums_to_one():
    fader = ZoneFader(3, crossfade=0.2)
    w = fader.advance(0, 0.05)
    assert w.tolist() == [1.0, 0.0, 0.0]
    times = 0.05 + np.arange(1, 11) * 0.01
    w = fader.advance(1, 0.15, times)
    assert np.allclose(w.sum(axis=1), 1.0)
    assert np.allclose(w[:, 1], np.arange(1, 11) * 0.05)
    # a change mid-fade stays smooth (no jump larger than one ramp step)
    times2 = 0.15 + np.arange(1, 31) * 0.01
    w2 = fader.advance(2, 0.45, times2)
    all_w = np.vstack([w, w2])
    assert np.allclose(all_w.sum(axis=1), 1.0)
    assert np.max(np.abs(np.diff(all_w, axis=0))) <= 0.051 + 1e-12
    assert w2[-1].tolist() == pytest.approx([0.0, 0.0, 1.0])


def test_zone_weights_blend_only_across_shared_walls():
    a = ShoeboxRoom((8.0, 6.0, 3.0), rt60=0.5)
    b = ShoeboxRoom((6.0, 2.5, 3.0), rt60=0.6, origin=(8.0, 2.0))
    env = Environment([a, b], blend=0.6)
    src = (4.0, 3.0)
    assert np.allclose(env.zone_weights((4.0, 3.0), src), [1.0, 0.0])  # deep inside
    assert np.allclose(env.zone_weights((11.0, 3.0), src), [0.0, 1.0])
    assert np.allclose(env.zone_weights((8.0, 3.0), src), [0.5, 0.5])  # in the doorway
    assert np.allclose(env.zone_weights((7.95, 1.0), src), [1.0, 0.0])  # a wall, no door
    xs = np.linspace(7.5, 8.5, 101)
    wb = np.array([env.zone_weights((x, 3.0), src)[1] for x in xs])
    assert np.all(np.diff(wb) >= 0) and wb[0] == 0.0 and wb[-1] == 1.0
    assert np.max(np.diff(wb)) < 0.05  # smooth: no jump at the wall
    hard = Environment([a, b], blend=0.0)
    assert np.allclose(hard.zone_weights((8.05, 3.0), src), [0.0, 1.0])
