"""Cached shoebox image-source structure, obtained once per room from pyroomacoustics.

In a shoebox every image source is an affine function of the real source
position: per axis ``x_img = s x + o`` with a mirror sign ``s = +-1`` and an
offset ``o = 2 n L``, and a wall-reflection amplitude product that does not
depend on the position (paper eq. 24; Allen and Berkley's image method).  We
run pyroomacoustics' image-source model at two reference positions, recover
``(s, o)`` per image and the damping, and then evaluate images for any source
position with two NumPy operations.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import pyroomacoustics as pra

from ..core.paper import SAMPLE_RATE

__all__ = ["ImageStructure", "image_structure", "pra_shoebox", "image_energy_profile"]


@dataclass(frozen=True, eq=False)
class ImageStructure:
    """Images of order <= ``max_order``: ``img = signs * src + offsets`` (room-local)."""

    signs: np.ndarray  # (n, 3), +-1
    offsets: np.ndarray  # (n, 3), m
    damping: np.ndarray  # (n,), amplitude product of the wall reflections
    orders: np.ndarray  # (n,), number of reflections
    max_order: int

    @property
    def n_images(self) -> int:
        """Number of image sources, including the direct path (order 0)."""
        return int(self.signs.shape[0])

    def positions(self, source_local: np.ndarray) -> np.ndarray:
        """Image positions ``(n, 3)`` for one room-local source position ``(3,)``."""
        return self.signs * source_local + self.offsets


def pra_shoebox(
    size: tuple[float, ...],
    wall_absorption: tuple[float, ...],
    max_order: int,
    fs: int = SAMPLE_RATE,
) -> pra.ShoeBox:
    """A fresh pyroomacoustics ShoeBox with explicit ``fs`` and ``max_order`` (no stale state)."""
    from .rooms import WALLS

    materials = {w: pra.Material(float(a)) for w, a in zip(WALLS, wall_absorption, strict=True)}
    return pra.ShoeBox(
        list(size), fs=int(fs), materials=materials, max_order=int(max_order), air_absorption=False
    )


def _pra_images(
    size: tuple[float, ...], absorption: tuple[float, ...], max_order: int, src: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    room = pra_shoebox(size, absorption, max_order)
    room.add_source(src.tolist())
    room.add_microphone(np.asarray(size) / 2.0)
    room.image_source_model()
    s = room.sources[0]
    return (
        np.asarray(s.images, dtype=np.float64).T,
        np.asarray(s.orders, dtype=np.int64),
        np.asarray(s.damping, dtype=np.float64),
    )


@functools.lru_cache(maxsize=64)
def image_structure(
    size: tuple[float, float, float], wall_absorption: tuple[float, ...], max_order: int
) -> ImageStructure:
    """The image structure of a shoebox up to ``max_order`` reflections (cached).

    Raises RuntimeError if pyroomacoustics' output is not the expected affine
    structure (which would mean its image ordering changed).
    """
    if max_order < 0:
        raise ValueError(f"max_order must be >= 0, got {max_order}")
    L = np.asarray(size, dtype=np.float64)
    if max_order == 0:
        return ImageStructure(
            signs=np.ones((1, 3)),
            offsets=np.zeros((1, 3)),
            damping=np.ones(1),
            orders=np.zeros(1, dtype=np.int64),
            max_order=0,
        )
    # Two generic reference positions (not symmetric, differ on every axis).
    p1 = L * np.array([0.31, 0.43, 0.37])
    p2 = L * np.array([0.62, 0.21, 0.71])
    i1, o1, d1 = _pra_images(size, wall_absorption, max_order, p1)
    i2, o2, d2 = _pra_images(size, wall_absorption, max_order, p2)
    if i1.shape != i2.shape or not np.array_equal(o1, o2):
        raise RuntimeError("pyroomacoustics image ordering differs between positions")
    signs = np.round((i2 - i1) / (p2 - p1))
    if not np.all(np.abs(signs) == 1):
        raise RuntimeError("pyroomacoustics images are not mirror images of the source")
    raw_off = i1 - signs * p1
    # Offsets are 2 n L exactly; snap away the float32 noise of the C++ engine.
    n = np.round(raw_off / (2.0 * L))
    offsets = 2.0 * n * L
    if not np.allclose(offsets, raw_off, atol=1e-3 * max(1.0, float(np.max(L)))):
        raise RuntimeError("pyroomacoustics image offsets are not multiples of 2 L")
    if d1.ndim != 2 or d1.shape[0] != 1:
        raise RuntimeError("expected single-band damping from pyroomacoustics")
    damping = d1[0].astype(np.float64)
    # Recompute the damping in double precision from the per-wall reflection counts.
    damping = _damping_from_cells(signs, n, wall_absorption, damping)
    order = np.argsort(o1, kind="stable")
    return ImageStructure(
        signs=signs[order],
        offsets=offsets[order],
        damping=damping[order],
        orders=o1[order],
        max_order=int(max_order),
    )


def cell_reflections(cell: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Reflections on the low and high wall of one axis to reach image cell index ``cell``.

    Cell ``i > 0`` needs ``ceil(i/2)`` high-wall and ``floor(i/2)`` low-wall
    reflections; ``i < 0`` the converse.
    """
    i = np.asarray(cell)
    a = np.abs(i)
    hi_first = (a + 1) // 2
    lo_second = a // 2
    high = np.where(i > 0, hi_first, lo_second)
    low = np.where(i > 0, lo_second, hi_first)
    return low, high


def _damping_from_cells(
    signs: np.ndarray, n: np.ndarray, absorption: tuple[float, ...], reference: np.ndarray
) -> np.ndarray:
    # image x = s x + 2 n L lies in cell i = 2n if s = +1, else 2n - 1.
    cells = np.where(signs > 0, 2 * n, 2 * n - 1).astype(np.int64)
    beta = np.sqrt(1.0 - np.asarray(absorption, dtype=np.float64))
    damp = np.ones(cells.shape[0])
    for axis in range(3):
        low, high = cell_reflections(cells[:, axis])
        damp *= beta[2 * axis] ** low * beta[2 * axis + 1] ** high
    if not np.allclose(damp, reference, rtol=1e-4, atol=1e-7):
        raise RuntimeError("pyroomacoustics damping does not match the wall reflection counts")
    return damp


def fibonacci_sphere(n: int) -> np.ndarray:
    """``n`` near-uniform unit vectors (deterministic)."""
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    r = np.sqrt(1.0 - z**2)
    phi = k * math.pi * (3.0 - math.sqrt(5.0))
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


@functools.lru_cache(maxsize=64)
def image_energy_profile(
    size: tuple[float, float, float],
    wall_absorption: tuple[float, ...],
    max_order: int,
    r_max: float,
    n_radii: int = 160,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Expected image-source energy per unit distance, split into kept and missing orders.

    Averaged over receiver positions in the room and directions, the image
    lattice has density ``1 / V``, so the ISM energy arriving from distance
    ``R`` per ``dR`` is ``4 pi / V * E[beta^2(cell)]`` (amplitude ``1 / R``).
    Returns ``(radii, all, kept)``: ``E[beta^2]`` over all cells and over the
    cells of order <= ``max_order``.  Deterministic quadrature (Fibonacci
    directions times a 2x2x2 grid of receiver offsets in the cell).
    """
    L = np.asarray(size, dtype=np.float64)
    with np.errstate(divide="ignore"):
        logb = np.log(np.maximum(1.0 - np.asarray(wall_absorption, dtype=np.float64), 1e-300))
    dirs = fibonacci_sphere(160)
    g = (np.arange(2) + 0.5) / 2.0
    mu = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    radii = np.linspace(0.0, r_max, n_radii)
    log_e = np.zeros((n_radii, dirs.shape[0], mu.shape[0]))
    order = np.zeros(log_e.shape, dtype=np.int64)
    for axis in range(3):
        u = mu[None, None, :, axis] + radii[:, None, None] * (dirs[None, :, None, axis] / L[axis])
        cell = np.floor(u).astype(np.int64)
        a = np.abs(cell)
        first = (a + 1) // 2
        second = a // 2
        pos = cell > 0
        high = np.where(pos, first, second)
        low = np.where(pos, second, first)
        log_e += low * logb[2 * axis] + high * logb[2 * axis + 1]
        order += a
    e = np.exp(log_e)
    e_all = e.mean(axis=(1, 2))
    e_kept = np.where(order <= max_order, e, 0.0).mean(axis=(1, 2))
    return radii, e_all, e_kept
