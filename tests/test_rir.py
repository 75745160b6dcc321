"""The per-pose RIR model: cached image sources against pyroomacoustics, tail statistics."""

from __future__ import annotations

import numpy as np
import pyroomacoustics as pra
import pytest
from scipy.signal import csd, welch

from auralservo.acoustics._images import image_structure, pra_shoebox
from auralservo.acoustics.decay import air_gain_table
from auralservo.acoustics.directivity import Cardioid
from auralservo.acoustics.rir import RIRModel
from auralservo.acoustics.rooms import WALLS, ShoeboxRoom, free_field

FS = 48000


@pytest.fixture
def no_pra_hpf():
    """pyroomacoustics high-passes its RIRs by default; switch it off, then restore."""
    old = pra.constants.get("rir_hpf_enable")
    pra.constants.set("rir_hpf_enable", False)
    yield
    pra.constants.set("rir_hpf_enable", old)


def _random_inside(rng, size, margin=0.3):
    return rng.uniform(margin, np.asarray(size) - margin)


def _sorted_rows(a: np.ndarray) -> np.ndarray:
    return a[np.lexsort(np.round(a, 6).T[::-1])]


MIXED = dict(west=0.1, east=0.35, south=0.2, north=0.5, floor=0.05, ceiling=0.6)


@pytest.mark.parametrize("order", [1, 2, 3])
@pytest.mark.parametrize(
    "room", [ShoeboxRoom((8.0, 6.0, 3.0), rt60=0.58), ShoeboxRoom((4.3, 7.1, 2.6), materials=MIXED)]
)
def test_cached_images_match_fresh_pyroomacoustics_at_random_positions(order, room):
    st = image_structure(room.size, room.wall_absorption, order)
    rng = np.random.default_rng(10 + order)
    for _ in range(4):
        src = _random_inside(rng, room.size)
        fresh = pra_shoebox(room.size, room.wall_absorption, order)
        fresh.add_source(src)
        fresh.add_microphone(np.asarray(room.size) / 2)
        fresh.image_source_model()
        ref = np.vstack([fresh.sources[0].images, fresh.sources[0].damping]).T
        mine = np.column_stack([st.positions(src), st.damping])
        assert mine.shape == ref.shape
        np.testing.assert_allclose(_sorted_rows(mine), _sorted_rows(ref), atol=2e-5)


@pytest.mark.parametrize("order", [1, 3])
def test_early_rir_matches_pyroomacoustics_rir_sample_for_sample(order, no_pra_hpf):
    room = ShoeboxRoom((7.0, 5.5, 2.8), rt60=0.45, air_absorption=False)
    model = RIRModel(room, fs=FS, max_order=order, tail=False)
    rng = np.random.default_rng(3)
    for _ in range(3):
        src = _random_inside(rng, room.size, 0.5)
        mid = _random_inside(rng, room.size, 0.5)
        mics = mid + np.array([[0.0, 0.155, 0.0], [0.0, -0.155, 0.0]])
        mine = model.early_rirs(src, 0.0, mics)
        fresh = pra_shoebox(room.size, room.wall_absorption, order)
        fresh.add_source(src)
        fresh.add_microphone_array(mics.T)
        fresh.compute_rir()
        for m in range(2):
            ref = np.asarray(fresh.rir[m][0], dtype=np.float64)
            n = min(ref.size, mine.shape[1])
            assert np.all(mine[m, n:] == 0) and np.all(np.abs(ref[n:]) < 1e-6)
            # pyroomacoustics uses a float32 sinc look-up table: agree to ~0.1 %
            assert np.max(np.abs(mine[m, :n] - ref[:n])) < 3e-3 * np.max(np.abs(ref))
            assert np.argmax(np.abs(mine[m])) == np.argmax(np.abs(ref))


def test_directional_image_gain_uses_emission_direction_towards_the_reflection_point():
    room = ShoeboxRoom((6.0, 5.0, 3.0), rt60=0.5)
    card = Cardioid(0.5)
    model = RIRModel(room, max_order=1, tail=False, directivity=card)
    src = np.array([1.5, 2.0, 1.2])
    mics = np.array([[4.0, 3.5, 0.4], [4.2, 3.3, 0.4]])
    facing = np.array([1.0, 0.4, 0.1])
    amp, dist = model.early_amplitudes(src, facing, mics)
    omni_amp, _ = RIRModel(room, max_order=1, tail=False).early_amplitudes(src, facing, mics)
    st = model.structure
    f = facing / np.linalg.norm(facing)
    for j in range(st.n_images):
        img = st.positions(src)[j]
        for m in range(2):
            # the ray leaves the real source towards the point where it hits the walls:
            # that direction is the image->mic direction with the mirrored axes flipped
            if st.orders[j] == 0:
                ray = mics[m] - src
            else:
                axis = int(np.flatnonzero(st.signs[j] < 0)[0])
                wall = 0.0 if img[axis] < 0 else room.size[axis]
                t = (wall - img[axis]) / (mics[m][axis] - img[axis])
                hit = img + t * (mics[m] - img)
                ray = hit - src
            cos = ray @ f / np.linalg.norm(ray)
            assert amp[m, j] == pytest.approx(omni_amp[m, j] * card.gain(cos), rel=1e-9)


def _schroeder_rt60(h: np.ndarray, lo: float = -5.0, hi: float = -25.0) -> float:
    edc = np.cumsum(h[::-1] ** 2)[::-1]
    edb = 10 * np.log10(edc / edc[0])
    i0, i1 = np.argmax(edb <= lo), np.argmax(edb <= hi)
    t = np.arange(h.size) / FS
    slope = np.polyfit(t[i0:i1], edb[i0:i1], 1)[0]
    return -60.0 / slope


@pytest.mark.parametrize("rt60", [0.3, 0.58, 0.9])
def test_schroeder_rt60_of_full_rirs_within_10_percent(rt60):
    room = ShoeboxRoom((8.0, 6.0, 3.0), rt60=rt60)
    model = RIRModel(room, rng=np.random.default_rng(7))
    rng = np.random.default_rng(8)
    for _ in range(3):
        src = _random_inside(rng, room.size, 0.5)
        mics = _random_inside(rng, room.size, 0.5) + np.array([[0, 0.155, 0], [0, -0.155, 0]])
        h = model.rirs(src, 0.0, mics)
        for m in range(2):
            for hi in (-25.0, -35.0):
                measured = _schroeder_rt60(h[m], hi=hi)
                assert abs(measured / rt60 - 1) < 0.10, (rt60, hi, measured)


@pytest.mark.parametrize("rt60", [0.3, 0.58, 0.9])
def test_direct_to_reverberant_ratio_follows_critical_distance(rt60):
    """DRR within 3 dB of Barron's revised theory at 1 to 3 m (mean over 12 poses per
    distance): ``(r_c / r)^2`` (Sabine's diffuse field) times ``exp(13.8 r / (c RT60))``,
    the reflections arriving after the direct sound and already decayed.

    The tail's level is the full image lattice's late energy (``RIRModel.late``), which
    sits up to 1.5 dB below the diffuse-field level in the 0.88 s room; the early images
    decay faster than the target at short RT60 (Eyring-like)."""
    room = ShoeboxRoom((8.0, 6.0, 3.0), rt60=rt60)
    model = RIRModel(room, rng=np.random.default_rng(1))
    rc = room.critical_distance()
    rng = np.random.default_rng(2)
    means = []
    for r in (1.0, 2.0, 3.0):
        errs = []
        while len(errs) < 12:
            mid = _random_inside(rng, room.size, 1.0)
            mid[2] = 0.4
            mics = mid + np.array([[0, 0.155, 0], [0, -0.155, 0]])
            ang = rng.uniform(0, 2 * np.pi)
            src = mics[0] + r * np.array([np.cos(ang), np.sin(ang), 0.0])
            src[2] = rng.uniform(0.6, 1.6)
            if not room.contains(src, margin=0.3):
                continue
            amp, dist = model.early_amplitudes(src, 0.0, mics)
            h = model.rirs(src, 0.0, mics)
            direct = amp[0, 0] ** 2
            drr = 10 * np.log10(direct / (np.sum(h[0] ** 2) - direct))
            barron = 20 * np.log10(rc / dist[0, 0]) + 10 * np.log10(
                np.exp(13.8 * dist[0, 0] / (343.0 * rt60)))  # fmt: skip
            errs.append(drr - barron)
        means.append(np.mean(errs))
        assert abs(np.mean(errs)) < 3.0, (rt60, r, np.mean(errs))
    # the reverberant energy must not depend strongly on distance: DRR falls ~ 20 dB/decade
    assert abs(means[-1] - means[0]) < 3.0


def test_tail_coherence_follows_diffuse_field_sinc():
    d = 0.31
    room = ShoeboxRoom((8.0, 6.0, 3.0), rt60=0.9)
    bands = [(60, 200), (200, 400), (400, 520), (580, 800), (2000, 6000)]
    est = np.zeros(len(bands))
    theory = np.zeros(len(bands))
    seeds = range(6)
    for seed in seeds:
        tail = RIRModel(room, mic_spacing=d, rng=seed).tail
        f, s12 = csd(tail[0], tail[1], fs=FS, nperseg=2048)
        _, s11 = welch(tail[0], fs=FS, nperseg=2048)
        _, s22 = welch(tail[1], fs=FS, nperseg=2048)
        coh = np.real(s12) / np.sqrt(s11 * s22)
        for b, (lo, hi) in enumerate(bands):
            sel = (f >= lo) & (f < hi)
            est[b] += np.mean(coh[sel]) / len(seeds)
            theory[b] = np.mean(np.sinc(2 * f[sel] * d / 343.0))
    np.testing.assert_allclose(est, theory, atol=0.12)
    assert est[0] > 0.6 and est[-1] < 0.1


def test_free_field_energy_falls_as_inverse_square():
    model = RIRModel(free_field(), tail=True)
    assert not model.has_tail and model.max_order == 0
    mics = np.array([[0.0, 0.155, 0.5], [0.0, -0.155, 0.5]])
    e = []
    dists = np.array([0.5, 1.0, 2.0, 4.0, 8.0])
    for r in dists:
        src = np.array([r, 0.0, 0.5])
        h = model.rirs(src, 0.0, mics)
        e.append(np.sum(h**2, axis=1))
        np.testing.assert_allclose(model.expected_energy_gains(src, 0.0, mics), e[-1], rtol=1e-3)
    e = np.array(e)
    l2 = dists**2 + 0.155**2
    np.testing.assert_allclose(e[:, 0] * l2, 1.0, rtol=0.03)
    np.testing.assert_allclose(e[:, 1] * l2, 1.0, rtol=0.03)


def test_expected_energy_gains_match_sum_of_squares_of_generated_rirs():
    room = ShoeboxRoom((6.5, 5.0, 2.9), rt60=0.5)
    model = RIRModel(room, rng=np.random.default_rng(4), directivity=Cardioid(0.5))
    rng = np.random.default_rng(5)
    ratios = []
    for _ in range(20):
        src = _random_inside(rng, room.size, 0.4)
        mics = _random_inside(rng, room.size, 0.4) + np.array([[0, 0.155, 0], [0, -0.155, 0]])
        facing = rng.uniform(-np.pi, np.pi)
        h = model.rirs(src, facing, mics)
        ratios.append(np.sum(h**2, axis=1) / model.expected_energy_gains(src, facing, mics))
    ratios = 10 * np.log10(np.array(ratios))
    assert abs(np.mean(ratios)) < 0.1
    assert np.max(np.abs(ratios)) < 1.0
    assert np.sum(model.tail**2, axis=1) == pytest.approx([model.tail_energy_omni] * 2)
    assert model.tail_energy() == pytest.approx(model.tail_energy_omni / 3.0)


def test_tail_is_deterministic_per_seed():
    room = ShoeboxRoom((6.0, 5.0, 3.0), rt60=0.4)
    a = RIRModel(room, rng=11).tail
    b = RIRModel(room, rng=np.random.default_rng(11)).tail
    c = RIRModel(room, rng=12).tail
    assert np.array_equal(a, b)
    assert not np.allclose(a, c)


def test_bad_poses_raise_clear_errors():
    model = RIRModel(ShoeboxRoom((6.0, 5.0, 3.0), rt60=0.4, origin=(2.0, 1.0)), rng=0)
    mics = np.array([[3.0, 2.0, 0.5], [3.0, 2.3, 0.5]])
    model.rirs([4.0, 3.0, 1.0], 0.0, mics)  # inside once the origin is applied
    with pytest.raises(ValueError, match="outside the room"):
        model.rirs([4.0, 3.0, 1.0], 0.0, mics - [2.5, 0.0, 0.0])
    with pytest.raises(ValueError, match="mic_xyz must have shape"):
        model.rirs([4.0, 3.0, 1.0], 0.0, mics[0])
    with pytest.raises(ValueError, match="source_xyz must be finite"):
        model.rirs([np.nan, 3.0, 1.0], 0.0, mics)
    with pytest.raises(ValueError, match="facing"):
        model.rirs([4.0, 3.0, 1.0], [0.0, 0.0, 0.0], mics)
    with pytest.raises(ValueError, match="max_order"):
        RIRModel(ShoeboxRoom((6.0, 5.0, 3.0), rt60=0.4), max_order=-1)
    assert set(WALLS) == {"west", "east", "south", "north", "floor", "ceiling"}


def test_source_outside_the_zone_keeps_direct_path_and_no_image_lands_on_the_mics():
    room = ShoeboxRoom((6.0, 5.0, 3.0), rt60=0.6)
    model = RIRModel(room, rng=0)
    mics = np.array([[0.5, 2.655, 0.5], [0.5, 2.345, 0.5]])
    outside = np.array([-0.5, 2.5, 0.5])  # 1 m away, behind the west wall
    amp, dist = model.early_amplitudes(outside, 0.0, mics)
    np.testing.assert_allclose(dist[:, 0], np.linalg.norm(mics - outside, axis=1))
    # naive mirroring would put the first west image at x = +0.5, on the microphones
    assert np.min(dist[:, 1:]) > 0.9
    assert np.all(amp[:, 1:] <= amp[:, :1])
    e = model.expected_energy_gains(outside, 0.0, mics)
    inside = model.expected_energy_gains(np.array([0.01, 2.5, 0.5]), 0.0, mics)
    assert np.all(e < inside)  # farther direct path, similar reverberation


def _pra_late_energy(room: ShoeboxRoom, src: np.ndarray, mics: np.ndarray) -> float:
    """Late energy (order > 3) of pyroomacoustics' full image set at these poses, mean of
    the microphones: ``sum damping^2 G(r) / r^2``, with the floor-ceiling partners that
    coincide at equal heights added as amplitudes (independent of decay.late_energy_fit's
    own lattice)."""
    pr = pra.ShoeBox(list(room.size), fs=48000, materials=pra.Material(room.wall_absorption[0]),
                     max_order=room.full_order)  # fmt: skip
    pr.add_source(src.tolist())
    pr.add_microphone_array(mics.T)
    pr.image_source_model()
    s = pr.sources[0]
    late = s.orders > 3
    img = s.images[:, late]
    damp = np.asarray(s.damping)[0, late]
    out = []
    for m in mics:
        d = np.linalg.norm(img - m[:, None], axis=0)
        amp = damp / d * np.sqrt(np.interp(d, *air_gain_table(48000)))
        # coinciding images (the same distance to 0.1 mm, 0.014 samples: pyroomacoustics
        # keeps its images in single precision) add as amplitudes
        key = np.round(d * 1e4).astype(np.int64)
        _, inv = np.unique(key, return_inverse=True)
        out.append(float(np.sum(np.bincount(inv, weights=amp) ** 2)))
    return float(np.mean(out))


def test_tail_level_follows_the_image_lattice_at_each_pose():
    """The tail's energy at a pose (RIRModel.tail_energy times the pose factor) equals the
    late energy of pyroomacoustics' full image set within 0.3 dB, at equal heights (where
    floor and ceiling images coincide, +1.5 dB) and unequal ones, near and far."""
    room = ShoeboxRoom((8.0, 6.0, 3.0), rt60=0.3)
    model = RIRModel(room, rng=0)
    half = np.array([[0.0, 0.155, 0.0], [0.0, -0.155, 0.0]])
    levels = {}
    for name, src, mid in (("equal near", [3.1, 2.2, 0.4], [2.0, 2.5, 0.4]),
                           ("equal far", [6.5, 4.5, 0.4], [2.5, 2.0, 0.4]),
                           ("unequal near", [3.1, 2.2, 1.3], [2.0, 2.5, 0.4]),
                           ("unequal far", [6.5, 4.5, 1.1], [2.5, 2.0, 0.4])):  # fmt: skip
        src, mics = np.array(src), np.array(mid) + half
        tail = model.tail_energy() * model.source_tail_factor(src, mics)
        truth = _pra_late_energy(room, src, mics)
        levels[name] = 10 * np.log10(tail)
        assert 10 * np.log10(tail / truth) == pytest.approx(0.0, abs=0.3), name
    assert levels["equal near"] - levels["unequal near"] == pytest.approx(1.5, abs=0.3)
    # the fixed tail this replaces was 0.4 dB above the unequal-height lattice here
    fixed = 10 * np.log10(model.tail_energy())
    assert fixed - levels["unequal near"] > 0.25
