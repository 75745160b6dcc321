"""The energy engine's compiled fast path against its NumPy reference (same numbers, draws)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from auralservo.acoustics import energy_engine as ee_mod
from auralservo.acoustics.directivity import Cardioid, Directivity, Loudspeaker, Omnidirectional
from auralservo.acoustics.energy_engine import EnergyEngine, _zone_stats_reference
from auralservo.acoustics.rir import MIC_TOLERANCE
from auralservo.acoustics.rooms import Environment, ShoeboxRoom, free_field

pytest.importorskip("numba")

HALF = np.array([[0.0, 0.155, 0.0], [0.0, -0.155, 0.0]])
RTOL = 1e-12


class _FirstOrder(Directivity):
    """``|p + (1 - p) cos|`` like Cardioid, but a class the compiled kernel does not know."""

    def __init__(self, p: float):
        self.p = p

    def gain(self, cos_angle):
        return np.abs(self.p + (1.0 - self.p) * np.clip(np.asarray(cos_angle), -1.0, 1.0))

    @property
    def directivity_factor(self) -> float:
        return 1.0 / (self.p**2 + (1.0 - self.p) ** 2 / 3.0)


class _LoudCardioid(Cardioid):
    """A Cardioid subclass with its own gain: must not take the compiled path."""

    def gain(self, cos_angle):
        return 0.5 * super().gain(cos_angle)


def _navigation() -> Environment:
    """The six zones of the navigation scenario (paper-navigation.toml)."""
    zones = [
        ((8.0, 6.0, 3.0), (0.0, 0.0), 0.58, 20.0),
        ((6.0, 4.0, 3.0), (8.0, 1.3), 0.62, 20.0),
        ((12.0, 2.4, 3.0), (14.0, 2.1), 0.68, 16.0),
        ((6.0, 7.0, 3.0), (26.0, 0.0), 0.88, 13.0),
        ((4.0, 8.0, 3.0), (27.0, 7.0), 0.70, 18.0),
        ((10.0, 6.0, 3.0), (24.0, 15.0), 0.62, 17.0),
    ]
    rooms = [ShoeboxRoom(s, rt60=rt, origin=o, noise_db=-snr) for s, o, rt, snr in zones]
    return Environment(rooms, crossfade=0.3, blend=0.6)


# name -> (environment, engine keyword arguments)
SETTINGS = {
    "paper-loudspeaker": (
        ShoeboxRoom((8.0, 6.0, 3.0), rt60=0.58),
        dict(max_order=3, directivity=Loudspeaker(), noise_power=1e-3),
    ),
    "paper-omni": (
        ShoeboxRoom((8.0, 6.0, 3.0), rt60=0.58),
        dict(max_order=3, noise_power=1e-3, self_noise_power=1e-4, gain_mismatch_db=1.5),
    ),
    "cardioid-no-tail": (
        ShoeboxRoom((5.0, 4.0, 2.7), rt60=0.45, origin=(2.0, -1.0)),
        dict(max_order=2, directivity=Cardioid(0.5), tail=False, gain_mismatch_db=-2.0),
    ),
    "figure-eight-bandlimited": (
        ShoeboxRoom((10.0, 7.0, 3.2), rt60=0.75, noise_db=-25.0),
        dict(
            max_order=3,
            directivity=Cardioid(0.0),
            bandwidth=8000.0,
            noise_coherence="independent",
            signal_power=2.5,
        ),
    ),
    "hypercardioid-order1": (
        ShoeboxRoom((6.0, 5.0, 3.0), rt60=0.9),
        dict(max_order=1, directivity=Cardioid(0.25), noise_power=5e-4, window=1024),
    ),
    "anechoic": (free_field(), dict(directivity=Loudspeaker(), noise_power=1e-4)),
}


def _random_pose(rng: np.random.Generator, room: ShoeboxRoom):
    """Mics inside, at a wall or just outside it (within MIC_TOLERANCE); source inside or
    out of the zone; facing a heading angle, a 2-vector or a 3-vector."""
    lo = np.array([room.origin[0], room.origin[1], 0.0])
    size = np.asarray(room.size)
    mid = lo + rng.uniform([0.3, 0.3, 0.2], size - [0.3, 0.3, 0.2])
    if rng.random() < 0.4:  # straddling a wall (a doorway): a mic may be outside
        axis = rng.integers(2)
        mid[axis] = lo[axis] + size[axis] * rng.integers(2) + rng.uniform(-0.3, 0.3)
    yaw = rng.uniform(-np.pi, np.pi)
    rot = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
    mics = mid + HALF @ rot.T
    mics = np.clip(mics, lo - 0.99 * MIC_TOLERANCE, lo + size + 0.99 * MIC_TOLERANCE)
    src = lo + rng.uniform([0.1, 0.1, 0.1], size - 0.1)
    if rng.random() < 0.3:  # in the next zone, or beyond
        axis = rng.integers(3)
        side = rng.integers(2)
        src[axis] = lo[axis] + size[axis] * side + (1 if side else -1) * rng.uniform(0.01, 3.0)
    kind = rng.integers(3)
    if kind == 0:
        facing = float(rng.uniform(-np.pi, np.pi))
    elif kind == 1:
        facing = rng.normal(size=2)
    else:
        facing = rng.normal(size=3)
    return src, facing, mics


def _assert_stats_equal(a, b, what=""):
    """Means to RTOL relative; covariances to RTOL of the variances' scale."""
    (ma, ca), (mb, cb) = a, b
    np.testing.assert_allclose(ma, mb, rtol=RTOL, atol=0, err_msg=what)
    scale = math.sqrt(abs(cb[0, 0] * cb[1, 1]))
    np.testing.assert_allclose(ca, cb, rtol=RTOL, atol=RTOL * scale, err_msg=what)


def _pair(env, kw, seed=0):
    fast = EnergyEngine(env, rng=seed, **kw)
    ref = EnergyEngine(env, rng=seed, **kw)
    ref._use_kernel = False  # the NumPy reference, _zone_stats_reference
    return fast, ref


@pytest.mark.parametrize("name", sorted(SETTINGS))
def test_kernel_equals_numpy_reference_on_random_poses(name):
    room, kw = SETTINGS[name]
    fast, ref = _pair(room, kw)
    assert fast._use_kernel
    rng = np.random.default_rng(sorted(SETTINGS).index(name))
    n_outside_mic = n_outside_src = 0
    for k in range(400):
        src, facing, mics = _random_pose(rng, room)
        local = room.to_local(mics)
        n_outside_mic += bool(np.any(local < 0) or np.any(local > np.asarray(room.size)))
        n_outside_src += not bool(room.contains(src))  # 3-D
        a = fast.statistics(src, facing, mics)
        b = ref.statistics(src, facing, mics)
        _assert_stats_equal((a.mean, a.cov), (b.mean, b.cov), f"{name} pose {k}")
        # and the reference itself, called directly on the zone
        _, fac, m = fast._check(src, facing, mics)
        direct = _zone_stats_reference(fast, ref._zones[0], np.asarray(src), fac, m, True)
        _assert_stats_equal((a.mean, a.cov), direct, f"{name} pose {k} (direct)")
    assert n_outside_mic >= 20 and n_outside_src >= 20  # the edge cases were exercised


@pytest.mark.parametrize("name", ["paper-loudspeaker", "paper-omni", "cardioid-no-tail"])
def test_same_draws_for_the_same_seed(name):
    room, kw = SETTINGS[name]
    fast, ref = _pair(room, kw, seed=123)
    rng = np.random.default_rng(7)
    for _ in range(200):
        pose = _random_pose(rng, room)
        np.testing.assert_allclose(fast.energies(*pose), ref.energies(*pose), rtol=RTOL, atol=0)
        np.testing.assert_allclose(
            fast.mean_energies(*pose), ref.mean_energies(*pose), rtol=RTOL, atol=0
        )
        a, b = fast.statistics(*pose), ref.statistics(*pose)
        np.testing.assert_allclose(fast.sample(a), _old_sample(ref._rng, b.mean, b.cov), rtol=RTOL)
    # the generators advanced identically
    assert fast._rng.standard_normal() == ref._rng.standard_normal()


def _old_statistics(eng: EnergyEngine, src, facing, mics, t=None):
    """EnergyEngine.statistics as it was before the fast path (Environment and ZoneFader
    calls, the NumPy reference per zone), on ``eng``'s own state."""
    src, fac, mics = eng._check(src, facing, mics)
    t = eng._clock + eng.period if t is None else t
    eng._clock = float(t)
    if len(eng._zones) == 1:
        return _zone_stats_reference(eng, eng._zones[0], src, fac, mics, True)
    target = eng.environment.zone_weights(0.5 * (mics[0, :2] + mics[1, :2]), src[:2])
    zone = int(np.argmax(target))
    weights = eng._fader.advance(target, eng._clock)
    heard = {}
    for i, z in enumerate(eng._zones):
        if weights[i] <= 0:
            z.last = None
            continue
        st = _zone_stats_reference(eng, z, src, fac, mics, i == zone)
        if st is not None:
            heard[i] = st
    # zones blend by their energy shares sin^2(pi w / 2), normalised (rooms.energy_weights)
    shares = np.sin(0.5 * np.pi * np.array([weights[i] for i in heard])) ** 2
    shares = shares / shares.sum()
    mean = sum(w * st[0] for w, st in zip(shares, heard.values()))
    cov = sum(w * st[1] for w, st in zip(shares, heard.values()))
    return mean, cov


def _old_sample(rng: np.random.Generator, mean, cov) -> np.ndarray:
    """EnergyEngine.sample(stats) (one draw) as it was."""
    v0 = max(float(cov[0, 0]), 1e-300)
    v1 = max(float(cov[1, 1]), 1e-300)
    m0, m1 = float(mean[0]), float(mean[1])
    rho = min(max(float(cov[0, 1]) / math.sqrt(v0 * v1), -0.999), 0.999)
    a0 = 1.0 / (9.0 * max(m0 * m0 / v0, 1.0))
    a1 = 1.0 / (9.0 * max(m1 * m1 / v1, 1.0))
    g0, g1 = rng.standard_normal(2)
    z1 = rho * g0 + math.sqrt(1.0 - rho * rho) * g1
    b0 = max(1.0 - a0 + g0 * math.sqrt(a0), 0.0)
    b1 = max(1.0 - a1 + z1 * math.sqrt(a1), 0.0)
    return np.array([m0 * b0**3, m1 * b1**3])


def _tour():
    """Along the navigation zones and back, pausing (settled fades) and turning."""
    pts = np.array([[1.0, 3.0], [12.0, 3.3], [25.5, 3.3], [29.0, 3.5], [29.0, 12.0],
                    [29.0, 17.0], [32.0, 19.0], [29.0, 17.0], [29.0, 3.5], [25.5, 3.3],
                    [7.6, 3.1]])  # fmt: skip
    out = []
    for a, b in zip(pts[:-1], pts[1:]):
        n = int(np.linalg.norm(b - a) / 0.04) + 1
        for s in np.linspace(0.0, 1.0, n, endpoint=False):
            out.append(a + s * (b - a))
        out.extend([b] * 15)  # stand still: the fade settles
    # jumps: the zone left behind fades out while the mics are far outside it (its last
    # statistics are held)
    for p in ([20.0, 3.3], [3.0, 3.0], [30.0, 18.0], [10.0, 3.0]):
        out.extend([p] * 10)
    return np.array(out)


@pytest.mark.parametrize("directivity", [Omnidirectional(), Loudspeaker()], ids=["omni", "ls"])
def test_six_zones_equal_the_original_statistics_and_draws(directivity):
    env = _navigation()
    kw = dict(max_order=2, directivity=directivity, noise_power=1e-3)
    fast = EnergyEngine(env, rng=5, **kw)
    old = EnergyEngine(env, rng=5, **kw)
    rng = np.random.default_rng(3)
    t = 0.0
    zones_seen = set()
    blended = 0
    for k, mid in enumerate(_tour()):
        yaw = 0.05 * k
        rot = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
        mics = np.array([mid[0], mid[1], 0.5]) + HALF @ rot.T
        src = np.array([mid[0] + 1.5 * np.cos(0.01 * k), mid[1] + rng.normal(0, 0.5), 0.4])
        facing = 0.3 * k
        t = t + 0.05 if k % 7 else None  # explicit times, and the engine's own clock
        e_fast = fast.energies(src, facing, mics, t)
        mean, cov = _old_statistics(old, src, facing, mics, t)
        e_old = _old_sample(old._rng, mean, cov)
        np.testing.assert_allclose(e_fast, e_old, rtol=RTOL, atol=0, err_msg=f"step {k}")
        assert fast.zone == int(np.argmax(env.zone_weights(0.5 * (mics[0, :2] + mics[1, :2]),
                                                           src[:2])))  # fmt: skip
        np.testing.assert_allclose(fast._fader.weights, old._fader.weights, rtol=1e-14, atol=0)
        assert fast._fader.time == old._fader.time
        zones_seen.add(fast.zone)
        blended += int(np.sum(fast._fader.weights > 0) > 1)
        t = fast._clock
    assert zones_seen == set(range(6))
    assert blended > 50


def _reference_zone_weights(env, r, s):
    """Environment.zone_weights written with numpy box tests, independently."""
    holds = [bool(z.contains(r)) for z in env.zones]
    both = [i for i, z in enumerate(env.zones) if holds[i] and z.contains(s)]
    robot = [i for i, h in enumerate(holds) if h]
    primary = (both or robot or [int(np.argmin([z.distance_xy(r) for z in env.zones]))])[0]
    w = np.zeros(len(env.zones))
    if len(env.zones) == 1 or env.blend <= 0:
        w[primary] = 1.0
        return w
    for i, z in enumerate(env.zones):
        q = np.asarray(r) - np.asarray(z.origin)
        depth = np.min(np.concatenate([q, np.asarray(z.size[:2]) - q]))
        x = np.clip((depth + env.blend / 2) / env.blend, 0.0, 1.0)
        w[i] = x * x * (3 - 2 * x) if depth > -env.blend / 2 else 0.0
    if w.sum() <= 0 or w[primary] <= 0:
        w[:] = 0.0
        w[primary] = 1.0
    return w / w.sum()


def test_zone_weights_equal_an_independent_reference():
    env = _navigation()
    rng = np.random.default_rng(11)
    n_outside = 0
    for _ in range(1500):
        r = rng.uniform([-2.0, -2.0], [36.0, 23.0])
        if rng.random() < 0.5:  # near a zone's wall, where zones blend
            z = env.zones[rng.integers(len(env.zones))]
            size = np.asarray(z.size[:2])
            r = np.asarray(z.origin) + rng.random(2) * size
            axis = rng.integers(2)
            r[axis] = z.origin[axis] + size[axis] * rng.integers(2) + rng.uniform(-0.5, 0.5)
        s = rng.uniform([-2.0, -2.0], [36.0, 23.0])
        n_outside += not any(z.contains(r) for z in env.zones)
        np.testing.assert_allclose(
            env.zone_weights(r, s), _reference_zone_weights(env, r, s), rtol=1e-12, atol=1e-15
        )
    assert n_outside > 50
    single = Environment([ShoeboxRoom((4.0, 3.0, 2.5), rt60=0.3)])
    assert single.zone_weights([9.0, 9.0], [1.0, 1.0]).tolist() == [1.0]
    sharp = Environment(env.zones, blend=0.0)
    np.testing.assert_array_equal(
        sharp.zone_weights([8.0, 3.0], [1, 1]), _reference_zone_weights(sharp, [8.0, 3.0], [1, 1])
    )


def test_unknown_directivity_falls_back_to_numpy_with_the_same_numbers():
    room, kw = SETTINGS["paper-loudspeaker"]
    kw = dict(kw, directivity=_FirstOrder(0.6))
    generic = EnergyEngine(room, rng=1, **kw)
    assert not generic._use_kernel
    assert not EnergyEngine(room, directivity=_LoudCardioid(0.5))._use_kernel
    fast = EnergyEngine(room, rng=1, **dict(kw, directivity=Loudspeaker()))
    assert fast._use_kernel
    rng = np.random.default_rng(2)
    for _ in range(100):
        pose = _random_pose(rng, room)
        np.testing.assert_allclose(generic.energies(*pose), fast.energies(*pose), rtol=RTOL)


def test_without_numba_the_numpy_path_is_used(monkeypatch):
    monkeypatch.setattr(ee_mod, "_kernel_module", lambda: None)
    room, kw = SETTINGS["paper-omni"]
    slow = EnergyEngine(room, rng=4, **kw)
    assert not slow._use_kernel
    monkeypatch.undo()
    fast = EnergyEngine(room, rng=4, **kw)
    assert fast._use_kernel
    rng = np.random.default_rng(5)
    for _ in range(50):
        pose = _random_pose(rng, room)
        np.testing.assert_allclose(slow.energies(*pose), fast.energies(*pose), rtol=RTOL)


def test_fft_convolution_of_the_tail_weights_equals_np_convolve():
    rng = np.random.default_rng(0)
    for n, m in [(10, 5), (3000, 511), (29571, 5119)]:
        a, b = rng.random(n), rng.random(m)
        ref = np.convolve(a, b)
        np.testing.assert_allclose(ee_mod._full_convolve(a, b), ref, rtol=0, atol=1e-12 * ref.max())
    # the zone's tail terms against the direct convolution
    eng = EnergyEngine(ShoeboxRoom((8.0, 6.0, 3.0), rt60=0.58), max_order=3)
    z = eng._zones[0]
    n = eng.window
    w = 1.0 - np.abs(np.arange(-(n - 1), n)) / n
    full = np.convolve(z.model.tail_density, w[::-1])
    g = full[n - 1 : n - 1 + z.g.size]
    np.testing.assert_allclose(z.g[: g.size], g, rtol=0, atol=1e-12 * g.max())


@pytest.mark.parametrize(
    "src, facing, mics, match",
    [
        ([1.0, 1.0], 0.0, HALF + [2, 2, 1], "source_xyz"),
        ([np.nan, 1.0, 1.0], 0.0, HALF + [2, 2, 1], "source_xyz"),
        ([np.nan, 1.0, 1.0], np.nan, HALF + [2, 2, 1], "source_xyz"),  # first error first
        ([1.0, 1.0, 1.0], 0.0, [[2, 2, 1]], "mic_xyz"),
        ([1.0, 1.0, 1.0], 0.0, HALF + [2, np.inf, 1], "mic_xyz"),
        ([1.0, 1.0, 1.0], np.nan, HALF + [2, 2, 1], "facing must be finite"),
        ([1.0, 1.0, 1.0], [0.0, 0.0], HALF + [2, 2, 1], "non-zero"),
        ([1.0, 1.0, 1.0], [1.0, 0.0, 0.0, 0.0], HALF + [2, 2, 1], "facing"),
        ([1.0, 1.0, 1.0], 0.0, HALF + [9.0, 2, 1], "outside the room"),
    ],
)
@pytest.mark.parametrize("kernel", [True, False])
def test_errors_are_unchanged(src, facing, mics, match, kernel):
    eng = EnergyEngine(ShoeboxRoom((8.0, 6.0, 3.0), rt60=0.58), max_order=1)
    eng._use_kernel = kernel
    for call in (eng.energies, eng.statistics, eng.mean_energies):
        with pytest.raises(ValueError, match=match):
            call(src, facing, mics)
    with pytest.raises(ValueError, match="t must be finite"):
        eng.energies([1.0, 1.0, 1.0], 0.0, HALF + [2, 2, 1], float("nan"))


def test_inputs_of_any_layout_and_type():
    room = ShoeboxRoom((8.0, 6.0, 3.0), rt60=0.58)
    eng = EnergyEngine(room, directivity=Loudspeaker(), rng=0)
    ref = EnergyEngine(room, directivity=Loudspeaker(), rng=0)
    ref._use_kernel = False
    big = np.zeros((3, 6))
    big[:, ::2] = np.array([[5.0, 4.0, 1.2], [2.0, 2.155, 0.5], [2.0, 1.845, 0.5]])
    src, mics = big[0, ::2], big[1:, ::2]  # strided views
    ro = mics.copy()
    ro.flags.writeable = False
    for args in [
        (src, np.float32(0.3), mics),
        (src.tolist(), np.int64(2), ro),
        (tuple(src), [1.0, 1.0], mics.tolist()),
        (src, np.array(0.3), mics),
    ]:
        a, b = eng.statistics(*args), ref.statistics(*args)
        _assert_stats_equal((a.mean, a.cov), (b.mean, b.cov))
