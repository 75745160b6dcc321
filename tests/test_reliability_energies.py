"""Energies in low precision: summed in float64; every real float dtype and int16/int32 PCM;
frame_energies and the streaming estimator accept exactly the same blocks."""

import numpy as np
import pytest

import auralservo as asv
from auralservo.sensing.energies import AudioInputError, StreamingEnergyEstimator

RNG = np.random.default_rng(7)
NOISE = RNG.uniform(-0.9, 0.9, size=(2560, 2))
DTYPES = [np.float16, np.float32, np.float64, np.longdouble, np.int16, np.int32,
          np.int8, np.int64, np.uint8, np.uint16, bool, np.complex64, np.complex128,
          object]  # fmt: skip


def as_dtype(x: np.ndarray, dtype) -> np.ndarray:
    if dtype in (np.int16, np.int32):
        return np.round(x * np.iinfo(dtype).max).astype(dtype)
    if dtype in (np.int8, np.int64, np.uint8, np.uint16):
        return np.round(np.abs(x) * 100).astype(dtype)
    return x.astype(dtype)


def outcome(fn):
    try:
        return fn()
    except AudioInputError as exc:
        return type(exc)


@pytest.mark.parametrize("dtype", DTYPES)
def test_frame_energies_and_the_streaming_estimator_accept_the_same_blocks(dtype):
    block = as_dtype(NOISE, dtype)
    direct = outcome(lambda: asv.frame_energies(block))
    est = StreamingEnergyEstimator()
    streamed = outcome(lambda: est.update(block))
    if direct is AudioInputError:
        assert streamed is AudioInputError
        return
    assert streamed is not AudioInputError
    (reading,) = streamed
    assert (reading.e_left, reading.e_right) == pytest.approx(direct, rel=1e-12)
    accepted = dtype in (np.float16, np.float32, np.float64, np.longdouble, np.int16, np.int32)
    assert accepted


@pytest.mark.parametrize(("dtype", "full_scale"), [(np.int16, 32768.0), (np.int32, 2.0**31)])
def test_integer_pcm_is_scaled_to_minus_one_one(dtype, full_scale):
    block = np.zeros((256, 2), dtype=dtype)
    block[:, 0] = np.iinfo(dtype).min  # -1.0 exactly
    block[:, 1] = np.iinfo(dtype).max // 2
    e_left, e_right = asv.frame_energies(block)
    assert e_left == 1.0
    assert e_right == pytest.approx((np.iinfo(dtype).max // 2 / full_scale) ** 2, rel=1e-12)


@pytest.mark.parametrize("dtype", [np.float16, np.float32])
def test_finite_low_precision_blocks_near_their_maximum_are_not_rejected(dtype):
    big = np.finfo(dtype).max / 2
    block = np.full((2560, 2), big, dtype=dtype)
    for energies in (asv.frame_energies(block), StreamingEnergyEstimator().update(block)[0][1:]):
        assert energies[0] == pytest.approx(float(big) ** 2, rel=1e-6)


def test_very_quiet_float32_audio_keeps_its_energy():
    quiet = (NOISE * 1e-25).astype(np.float32)  # squares underflow float32
    e_left, e_right = asv.frame_energies(quiet)
    expected = np.mean(quiet.astype(np.float64) ** 2, axis=0)
    assert e_left > 0 and e_right > 0
    assert (e_left, e_right) == pytest.approx(tuple(expected), rel=1e-9)
    reading = StreamingEnergyEstimator().update(quiet)[0]
    assert (reading.e_left, reading.e_right) == pytest.approx(tuple(expected), rel=1e-9)
