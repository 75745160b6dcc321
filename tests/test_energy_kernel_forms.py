"""The compiled energy kernel's faster forms against their plain definitions: the coherent
pairs' sorted-window sum (``coherent_sums``) against ``rir.coherent_cross_energy``, on the
inputs that stress a sort (ties, equal times, a pair exactly one span apart, one image),
and the kernel table's power-of-two grid test (``_pow2_grid``)."""

from __future__ import annotations

import numpy as np
import pytest

from auralservo.acoustics import rir
from auralservo.rng import as_rng

pytest.importorskip("numba")

from auralservo.acoustics import _energy_kernels as ek  # noqa: E402

RTOL = 1e-12
SPAN = rir.COHERENCE_SPAN  # samples


def _kernel_pair_sums(amp: np.ndarray, times: np.ndarray, table: np.ndarray,
                      order: np.ndarray | None = None) -> np.ndarray:  # fmt: skip
    n = amp.shape[1]
    order = ek.new_order(n) if order is None else order
    c0, c1 = ek.coherent_sums(amp[0], times[0], amp[1], times[1], n, table,
                              rir.COHERENCE_STEP, order, np.empty(n + 1, dtype=np.int64),
                              np.empty(4 * n + 2))  # fmt: skip
    return 2.0 * np.array([c0, c1])


def _arrival_order(times: np.ndarray) -> np.ndarray:
    """The order the kernel defines: at microphone 0 by time, ties by index; at
    microphone 1 by time, ties by the time at microphone 0, then by index."""
    idx = np.arange(times.shape[1])
    o0 = np.lexsort((idx, times[0]))
    o1 = np.lexsort((idx, times[0], times[1] / rir.COHERENCE_STEP))
    return np.concatenate([o0, o1]).astype(np.int32)


def _cases():
    rng = as_rng(7)
    n = 63
    # a room's spread: arrivals over a few thousand samples, clustered in pairs
    spread = np.sort(rng.uniform(200.0, 4000.0, size=(2, n)), axis=1)
    spread[:, 1::2] = spread[:, 0::2][:, : n // 2] + rng.uniform(0.0, 5.0, size=(2, n // 2))
    yield "clustered", rng.uniform(0.1, 1.0, size=(2, n)), rng.permuted(spread, axis=1)
    # every image within the span of every other: all pairs count
    yield "dense", rng.uniform(0.1, 1.0, size=(2, n)), rng.uniform(100.0, 100.0 + SPAN, (2, n))
    # exact ties, and all times equal (one bucket, no width)
    tied = np.repeat(rng.uniform(100.0, 900.0, size=(2, 9)), 7, axis=1)
    yield "ties", rng.uniform(0.1, 1.0, size=(2, 63)), tied
    yield "equal", rng.uniform(0.1, 1.0, size=(2, 20)), np.full((2, 20), 321.5)
    # a pair exactly one span apart counts (rho's last value), one just beyond does not
    yield "span edge", np.ones((2, 3)), np.array([[10.0, 10.0 + SPAN, 10.0 + 2 * SPAN + 1e-9],
                                                  [5.0, 5.0 + SPAN + 1e-9, 900.0]])  # fmt: skip
    # microphone 1's order far from microphone 0's (the insertion from it still sorts)
    t0 = rng.uniform(100.0, 3000.0, size=n)
    yield "reversed", rng.uniform(0.1, 1.0, size=(2, n)), np.stack([t0, 3100.0 - t0])
    yield "two images", np.array([[0.5, 0.25], [1.0, 2.0]]), np.array([[40.0, 12.0], [7.0, 7.5]])


@pytest.mark.parametrize("name, amp, times", list(_cases()), ids=[c[0] for c in _cases()])
def test_coherent_sums_match_the_pairwise_definition(name, amp, times):
    kernel = rir.coherence_table()
    # another table on the same step whose last value is not 0 (as a band's may not be)
    other = 0.2 + 0.5 * np.cos(np.linspace(0.0, 6.0, kernel.size))
    tables = [kernel, other]
    for table in tables:
        got = _kernel_pair_sums(amp, times, table)
        ref = rir.coherent_cross_energy(amp, times, table)
        np.testing.assert_allclose(got, ref, rtol=RTOL, atol=1e-14 * np.abs(ref).max(),
                                   err_msg=name)  # fmt: skip


@pytest.mark.parametrize("name, amp, times", list(_cases()), ids=[c[0] for c in _cases()])
def test_coherent_sums_do_not_depend_on_the_order_they_start_from(name, amp, times):
    """A kept order (the batched world's, from the robot's last pose) gives the same bits as
    none: the sort ends in one order, whatever the start. It also returns that order."""
    table = rir.coherence_table()
    n = amp.shape[1]
    fresh = ek.new_order(n)
    want = _kernel_pair_sums(amp, times, table, fresh)
    np.testing.assert_array_equal(fresh, _arrival_order(times), err_msg=name)
    rng = as_rng(11)
    starts = [fresh.copy(), np.concatenate([np.arange(n)[::-1]] * 2),
              np.concatenate([rng.permutation(n), rng.permutation(n)])]  # fmt: skip
    # the order of a nearby pose: the times moved by a little
    nudged = times + rng.uniform(-3.0, 3.0, size=times.shape)
    near = ek.new_order(n)
    _kernel_pair_sums(amp, nudged, table, near)
    starts.append(near)
    for start in starts:
        order = start.astype(np.int32)
        got = _kernel_pair_sums(amp, times, table, order)
        assert got.tolist() == want.tolist(), name  # bit for bit
        np.testing.assert_array_equal(order, fresh, err_msg=name)


def test_coherent_sums_of_one_image_are_zero():
    assert _kernel_pair_sums(np.ones((2, 1)), np.ones((2, 1)), rir.coherence_table()).tolist() == [
        0.0,
        0.0,
    ]


def test_pow2_grid_accepts_only_exact_power_of_two_grids():
    ok, inv = ek._pow2_grid(np.linspace(0.0, 1.0, 65))
    assert ok and inv == 64.0
    assert not ek._pow2_grid(np.linspace(0.0, 1.0, 11))[0]  # spacing 0.1: not a power of two
    bent = np.linspace(0.0, 1.0, 65)
    bent[30] += 1e-12
    assert not ek._pow2_grid(bent)[0]
    assert not ek._pow2_grid(np.linspace(0.25, 1.0, 4))[0]  # does not start at 0
