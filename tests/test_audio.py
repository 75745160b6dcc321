"""Energies from audio: frame_energies (eq. 8 over a window) and the streaming estimator."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import auralservo as asv
from auralservo.sensing.energies import AudioInputError, EnergyReading, StreamingEnergyEstimator

WINDOW = 2560  # 10 frames of 256 samples (Sec. VI-A)


def _noise(seed: int, n: int, gains=(1.0, 0.5)) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.normal(size=(n, 2)) * np.asarray(gains)


def _hand_energies(block: np.ndarray) -> tuple[float, float]:
    b = np.asarray(block, dtype=np.float64)
    n = b.shape[0]
    return (
        sum(float(v) * float(v) for v in b[:, 0]) / n,
        sum(float(v) * float(v) for v in b[:, 1]) / n,
    )


# -- frame_energies -------------------------------------------------------------------------------
@pytest.mark.parametrize("left_channel", [0, 1])
def test_frame_sized_float32_blocks_give_the_readings_of_the_whole(left_channel):
    # A sound card's blocks are one frame each: the estimator's copy-free path must agree
    # with the general one, channel order included, after an odd block too.
    mics = asv.MicPair(left_channel=left_channel)
    data = _noise(6, 4 * WINDOW, gains=(1.0, 2.0)).astype(np.float32)
    whole = StreamingEnergyEstimator(hop=1, mics=mics).update(data)
    est = StreamingEnergyEstimator(hop=1, mics=mics)
    sizes = [256] * 20 + [100, 156] + [256] * (4 * WINDOW // 256 - 21)
    framed = _feed(est, data, sizes)
    assert [r.sample for r in framed] == [r.sample for r in whole]
    for a, b in zip(framed, whole):
        assert a.e_left == pytest.approx(b.e_left, rel=1e-12)
        assert a.e_right == pytest.approx(b.e_right, rel=1e-12)
    assert framed[-1].e_right / framed[-1].e_left == pytest.approx(
        4.0 if left_channel == 0 else 0.25, rel=0.2)


@pytest.mark.parametrize("n", [1, 2, 3, 256, 2560, 1001])
def test_frame_energies_equals_hand_computation(n):
    block = _noise(n, n, gains=(2.0, 0.3))
    e_left, e_right = asv.frame_energies(block)
    hand = _hand_energies(block)
    assert isinstance(e_left, float) and isinstance(e_right, float)
    assert e_left == pytest.approx(hand[0], rel=1e-12)
    assert e_right == pytest.approx(hand[1], rel=1e-12)


def test_frame_energies_of_known_signals():
    n = 4800
    t = np.arange(n) / 48000.0
    sine = np.sin(2 * np.pi * 1000 * t)  # 100 whole periods: mean square exactly 1/2
    block = np.column_stack([3.0 * sine, np.full(n, -0.25)])
    e_left, e_right = asv.frame_energies(block)
    assert e_left == pytest.approx(9.0 / 2, rel=1e-9)
    assert e_right == pytest.approx(0.0625, rel=1e-12)


def test_channel_order_follows_mic_pair():
    block = _noise(1, 500, gains=(1.0, 0.1))
    e0, e1 = _hand_energies(block)
    assert asv.frame_energies(block) == pytest.approx((e0, e1), rel=1e-12)
    assert asv.frame_energies(block, asv.MicPair(left_channel=0)) == pytest.approx((e0, e1))
    swapped = asv.frame_energies(block, asv.MicPair(left_channel=1))
    assert swapped == pytest.approx((e1, e0), rel=1e-12)
    assert swapped[0] < swapped[1]


def test_silence_gives_zero_energies():
    assert asv.frame_energies(np.zeros((256, 2))) == (0.0, 0.0)
    assert asv.frame_energies(np.zeros((1, 2), dtype=np.float32)) == (0.0, 0.0)


def test_float32_works():
    block64 = _noise(2, 2560)
    block32 = block64.astype(np.float32)
    e32 = asv.frame_energies(block32)
    assert all(np.isfinite(e32))
    assert e32 == pytest.approx(_hand_energies(block32), rel=1e-5)


def test_list_input_is_accepted_as_array():
    block = [[1.0, 2.0], [3.0, 4.0]]
    assert asv.frame_energies(block) == pytest.approx((5.0, 10.0))


@pytest.mark.parametrize(
    ("shape", "words"),
    [
        ((256,), "shape"),
        ((256, 3), "shape"),
        ((256, 1), "shape"),
        ((2, 256), "shape"),
        ((2, 3), "shape"),
        ((2, 2, 2), "shape"),
        ((0, 2), "empty"),
        ((), "shape"),
    ],
)
def test_wrong_shapes_raise(shape, words):
    with pytest.raises(AudioInputError, match=words):
        asv.frame_energies(np.zeros(shape))


@pytest.mark.parametrize("dtype", [np.int8, np.int64, np.uint8, np.uint16, bool, complex])
def test_non_float_dtype_raises(dtype):
    with pytest.raises(AudioInputError, match="real floating point or int16/int32 PCM"):
        asv.frame_energies(np.ones((64, 2), dtype=dtype))


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf, 1e200, -1e200, 1.7e308])
@pytest.mark.parametrize("channel", [0, 1])
def test_nonfinite_or_overflowing_samples_raise(bad, channel):
    block = _noise(3, 300)
    block[123, channel] = bad
    with pytest.raises(AudioInputError, match=rf"channel\(s\) \[{channel}\]"):
        asv.frame_energies(block)
    assert issubclass(AudioInputError, ValueError)


def test_finite_float32_whose_squares_overflow_float32_is_summed_in_float64():
    block = np.full((10, 2), 1e30, dtype=np.float32)  # squares overflow float32, not float64
    e_left, e_right = asv.frame_energies(block)
    assert e_left == pytest.approx(float(np.float32(1e30)) ** 2, rel=1e-12) == e_right


# -- StreamingEnergyEstimator ----------------------------------------------------------------------
def _feed(est: StreamingEnergyEstimator, data: np.ndarray, sizes) -> list[EnergyReading]:
    out: list[EnergyReading] = []
    pos = 0
    for size in sizes:
        if pos >= len(data):
            break
        out.extend(est.update(data[pos : pos + size]))
        pos += size
    if pos < len(data):
        out.extend(est.update(data[pos:]))
    return out


def _check_readings(readings, data, window=WINDOW, mics=None):
    for r in readings:
        assert window <= r.sample <= len(data)
        expected = asv.frame_energies(data[r.sample - window : r.sample], mics)
        assert r.e_left == pytest.approx(expected[0], rel=1e-12)
        assert r.e_right == pytest.approx(expected[1], rel=1e-12)


def test_default_framing_is_the_papers():
    est = StreamingEnergyEstimator()
    assert (est.fs, est.frame_length, est.n_frames, est.hop) == (48000, 256, 10, 10)
    assert est.window_length == WINDOW
    assert est.latest is None


def test_readings_match_frame_energies_of_last_window():
    data = _noise(4, 5 * WINDOW + 77, gains=(1.0, 3.0))
    est = StreamingEnergyEstimator()
    readings = est.update(data)
    assert [r.sample for r in readings] == [WINDOW * k for k in range(1, 6)]
    _check_readings(readings, data)
    assert est.latest == readings[-1]
    assert est.time_of(readings[0]) == pytest.approx(WINDOW / 48000)


@settings(max_examples=40, deadline=None, derandomize=True)
@given(
    sizes=st.lists(st.integers(1, 3000), min_size=1, max_size=40),
    hop=st.sampled_from([1, 3, 10, 13]),
)
def test_chunking_does_not_change_readings(sizes, hop):
    data = _noise(5, 4 * WINDOW + 300)
    whole = StreamingEnergyEstimator(hop=hop).update(data)
    chunked = _feed(StreamingEnergyEstimator(hop=hop), data, sizes)
    assert len(chunked) == len(whole)
    for a, b in zip(chunked, whole):
        assert a.sample == b.sample
        assert a.e_left == pytest.approx(b.e_left, rel=1e-12)
        assert a.e_right == pytest.approx(b.e_right, rel=1e-12)
    _check_readings(chunked, data)


@pytest.mark.parametrize(
    ("n_frames", "hop"), [(10, 1), (10, 10), (10, 3), (10, 15), (4, 2), (1, 1)]
)
def test_hop_semantics_and_sample_indices(n_frames, hop):
    fl = 32
    n_total_frames = 60
    data = _noise(6, fl * n_total_frames + 5)
    est = StreamingEnergyEstimator(frame_length=fl, n_frames=n_frames, hop=hop)
    readings = _feed(est, data, [fl] * (n_total_frames + 1))
    first = max(n_frames, hop)
    expected_frames = list(range(first, n_total_frames + 1, hop))
    assert [r.sample for r in readings] == [k * fl for k in expected_frames]
    _check_readings(readings, data, window=fl * n_frames)


def test_hop_one_reads_every_frame_once_full():
    data = _noise(7, WINDOW + 5 * 256)
    est = StreamingEnergyEstimator(hop=1)
    got = [len(est.update(data[k : k + 256])) for k in range(0, len(data), 256)]
    assert got == [0] * 9 + [1] * 6


def test_hop_ten_reads_every_ten_frames():
    data = _noise(8, 3 * WINDOW)
    est = StreamingEnergyEstimator(hop=10)
    got = [len(est.update(data[k : k + 256])) for k in range(0, len(data), 256)]
    assert got == ([0] * 9 + [1]) * 3


def test_streaming_channel_order_follows_mic_pair():
    data = _noise(9, WINDOW, gains=(1.0, 0.1))
    r0 = StreamingEnergyEstimator().update(data)[0]
    r1 = StreamingEnergyEstimator(mics=asv.MicPair(left_channel=1)).update(data)[0]
    assert (r1.e_left, r1.e_right) == pytest.approx((r0.e_right, r0.e_left), rel=1e-12)
    assert r0.e_left > r0.e_right


def test_streaming_float32_matches_float64_of_same_samples():
    data32 = _noise(10, 2 * WINDOW).astype(np.float32)
    r32 = StreamingEnergyEstimator().update(data32)
    r64 = StreamingEnergyEstimator().update(data32.astype(np.float64))
    assert len(r32) == len(r64) == 2
    for a, b in zip(r32, r64):
        assert (a.e_left, a.e_right) == pytest.approx((b.e_left, b.e_right), rel=1e-6)


def test_reset_forgets_everything():
    data = _noise(11, WINDOW + 100)
    est = StreamingEnergyEstimator()
    est.update(data[:2000])
    est.reset()
    assert est.latest is None
    readings = est.update(data[100:])
    assert [r.sample for r in readings] == [WINDOW]
    _check_readings(readings, data[100:])


@pytest.mark.parametrize(
    "bad",
    [
        np.full((100, 2), np.nan),
        np.full((100, 2), 1e200),
        np.ones((100, 3)),
        np.ones(100),
        np.ones((0, 2)),
        np.ones((100, 2), dtype=np.int64),
    ],
    ids=["nan", "overflow", "three-channels", "mono", "empty", "int64"],
)
def test_rejected_block_leaves_state_untouched(bad):
    data = _noise(12, 3 * WINDOW + 50)
    sizes = [700] * (len(data) // 700) + [len(data) % 700]
    reference = _feed(StreamingEnergyEstimator(hop=3), data, sizes)
    assert len(reference) > 3
    est = StreamingEnergyEstimator(hop=3)
    got = []
    pos = 0
    for k, size in enumerate(sizes):
        if k in (2, 7):  # pending samples are mid-frame here
            latest_before = est.latest
            with pytest.raises(AudioInputError):
                est.update(bad)
            with pytest.raises(AudioInputError):
                est.update(data[pos : pos + size], fs=44100)
            assert est.latest == latest_before
        got.extend(est.update(data[pos : pos + size]))
        pos += size
    assert pos == len(data)
    assert got == reference


def test_partial_nan_block_is_rejected_whole():
    data = _noise(13, 2 * WINDOW)
    est = StreamingEnergyEstimator()
    est.update(data[:1000])
    bad = data[1000:2000].copy()
    bad[-1, 1] = np.nan  # the complete frames before the NaN must not be consumed either
    with pytest.raises(AudioInputError):
        est.update(bad)
    readings = est.update(data[1000:])
    assert readings == StreamingEnergyEstimator().update(data)


def test_fs_mismatch_raises_and_matching_fs_is_accepted():
    est = StreamingEnergyEstimator(fs=16000, frame_length=160, n_frames=2, hop=1)
    block = _noise(14, 320)
    with pytest.raises(AudioInputError, match="16000"):
        est.update(block, fs=48000)
    assert est.update(block, fs=16000)[0].sample == 320


@pytest.mark.parametrize("name", ["fs", "frame_length", "n_frames", "hop"])
@pytest.mark.parametrize("value", [0, -1, 1.5, 256.0, True, "256", None])
def test_bad_constructor_parameters_raise(name, value):
    with pytest.raises(ValueError, match=name):
        StreamingEnergyEstimator(**{name: value})


@pytest.mark.parametrize("name", ["frame_length", "n_frames", "hop"])
@pytest.mark.parametrize("np_type", [np.int64, np.int32, np.int16, np.uint16])
def test_numpy_integer_parameters_behave_like_python_ints(name, np_type):
    # The constructor accepts numpy integers (its check names np.integer), so they must work.
    params = {"frame_length": 256, "n_frames": 10, "hop": 2}
    data = _noise(15, 40000)
    expected = StreamingEnergyEstimator(**params).update(data)
    est = StreamingEnergyEstimator(**{**params, name: np_type(params[name])})
    assert est.window_length == WINDOW
    assert est.update(data) == expected
