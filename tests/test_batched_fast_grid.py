"""The fast mode's step hears through each episode's reflection grid: at the grid's nodes
its means are the per-pose fast means, between them within the interpolation's error;
its tail's exponential is the library's."""

from __future__ import annotations

import math

import numpy as np
import pytest

from auralservo.acoustics import _energy_kernels as ek
from auralservo.batched import BatchedWorld
from auralservo.batched import _fast_step as fk
from auralservo.batched import _kernels as bk
from auralservo.experiments.schema import load_scenario

ROOMY = {"start_x": (1.0, 7.0), "start_y": (1.0, 5.0), "start_theta": (-math.pi, math.pi),
         "source_x": (1.0, 7.0), "source_y": (1.0, 5.0),
         "source_heading": (-math.pi, math.pi), "snr_db": (10.0, 30.0)}  # fmt: skip


def _world(name: str, n: int = 16, seed: int = 3) -> BatchedWorld:
    sc = load_scenario(name)
    if sc["source"]["trajectory"]["kind"] != "static":  # the room: a static white source in it
        sc = sc.with_overrides(**{"source.trajectory": {"kind": "static", "position": [1.5, 3.0]},
                                  "source.signal": {"kind": "white", "power": 1.0}})  # fmt: skip
    world = BatchedWorld(sc, n, ranges=ROOMY, mode="fast")
    world.reset(seed)
    return world


def _step_means(world: BatchedWorld, i: int, m) -> tuple[int, np.ndarray]:
    t = world._tables()
    out = np.zeros(3)
    st = fk.step_means(world.source[i], *world._fxy[i], m[0], m[1], m[3], m[4], m[2],
                       float(world._noise[i]), int(world.room[i]), t.rpar, t.acoef, t.inv_dmax,
                       t.imt, t.late_ea, world._grid[i], *world._grid_shape, world._grid_inv,
                       t.coh, t.pairs, t.npair, world._coef, world._kbar,
                       t.halvings, out)  # fmt: skip
    return st, out


def _pose_means(world: BatchedWorld, i: int, m) -> tuple[int, np.ndarray]:
    """The per-pose fast means (``_fast_step._means``: every image evaluated at the pose)."""
    t = world._tables()
    r = int(world.room[i])
    out = np.zeros(5)
    st = fk.zone_means(*world.source[i], *m, *world._fxy[i], world.par[i], r, t.acoef,
                       t.inv_dmax[r], t.coh, t.imt, t.pairs, t.npair[r], world._coef,
                       world._kbar, out)  # fmt: skip
    return st, out[:3]


@pytest.mark.parametrize("name", ["paper-positioning", "paper-quadrotor"])
def test_at_the_grid_nodes_the_step_hears_the_per_pose_fast_means(name):
    """A pose facing +x puts its left microphone at a chosen node: there the grid is not
    interpolated, so the left channel is the per-pose image sum (float32 rounding); a grid
    transposed, shifted by a node or built for another source fails this."""
    world = _world(name)
    off, spacing, height = world._geom
    nx, ny = world._grid_shape
    hx, hy = 1.0 / world._grid_inv[0], 1.0 / world._grid_inv[1]
    zone = world.scenario["environment"]["zones"][0]
    ox, oy = zone["origin"]
    rng = np.random.default_rng(0)
    checked = 0
    for i in range(world.n):
        for _ in range(6):
            jx, jy = int(rng.integers(2, nx - 2)), int(rng.integers(2, ny - 2))
            pose = (ox + jx * hx - off, oy + jy * hy - 0.5 * spacing, 0.0)
            m = bk._mics(*pose, off, spacing, height)
            assert m[0] == pytest.approx(ox + jx * hx, abs=1e-12)
            s_grid, grid = _step_means(world, i, m)
            s_pose, pose_means = _pose_means(world, i, m)
            assert s_grid == s_pose
            if s_grid != ek.OK:
                continue
            np.testing.assert_allclose(grid[0], pose_means[0], rtol=3e-6)
            checked += 1
    assert checked > 60


@pytest.mark.parametrize("name", ["paper-positioning", "paper-orientation", "paper-quadrotor",
                                  "hall-following"])  # fmt: skip
def test_between_the_nodes_the_step_is_within_the_interpolations_error(name):
    """At random poses the step's means (bilinear in the grid) against the per-pose fast
    means: measured within 0.04 dB in level and 0.05 dB in ILD at single poses, 0.002 dB
    on average, in the built-in rooms."""
    world = _world(name)
    zone = world.scenario["environment"]["zones"][0]
    (ox, oy), (lx, ly) = zone["origin"], zone["size"][:2]
    rng = np.random.default_rng(1)
    level, ild, share = [], [], []
    for i in range(world.n):
        for _ in range(16):
            pose = (ox + rng.uniform(0.5, lx - 0.5), oy + rng.uniform(0.5, ly - 0.5),
                    rng.uniform(-math.pi, math.pi))  # fmt: skip
            m = bk._mics(*pose, *world._geom.tolist())
            s_grid, grid = _step_means(world, i, m)
            s_pose, pose_means = _pose_means(world, i, m)
            assert s_grid == s_pose
            if s_grid != ek.OK:
                continue
            level.append(10 * np.log10(grid[:2].sum() / pose_means[:2].sum()))
            ild.append(10 * np.log10(grid[1] / grid[0]) - 10 * np.log10(pose_means[1]
                                                                         / pose_means[0]))
            share.append(grid[2] / pose_means[2] - 1.0)
    level, ild = np.array(level), np.array(ild)
    assert level.size > 200
    assert np.abs(level).max() < 0.1 and abs(level.mean()) < 0.01
    assert np.abs(ild).max() < 0.1 and abs(ild.mean()) < 0.01
    assert np.abs(share).max() < 0.03


def test_the_tails_exponential_is_the_librarys():
    for bound in (0.05, 0.1, 0.125, 0.3, 1.0, 5.0, 8.0):
        h = fk.exp_halvings(bound)
        assert bound * 0.5**h <= 0.125 and (h == 0 or bound * 0.5 ** (h - 1) > 0.125)
        x = np.linspace(-bound, bound, 101)
        got = np.array([_exp(v, h) for v in x])
        np.testing.assert_allclose(got, np.exp(x), rtol=4e-15 * 2**h)
    with pytest.raises(ValueError, match="late level"):
        fk.exp_halvings(9.0)


def _exp(x: float, halvings: int) -> float:
    return fk.exp_near0(x, halvings)


def test_the_grid_spans_the_zone_with_its_corners_at_most_its_spacing_apart():
    world = _world("hall-following", n=2)
    zone = world.scenario["environment"]["zones"][0]
    for c, v, inv in zip(world._grid_shape, zone["size"][:2], world._grid_inv):
        assert (c - 1) / inv == pytest.approx(v)  # the corners are nodes
        assert 1.0 / inv <= fk.GRID_SPACING + 1e-12
        assert 1.0 / inv > fk.GRID_SPACING * (c - 2) / (c - 1)  # no node more than needed
    assert world._grid.shape == (2, world._grid_shape[0] * world._grid_shape[1])


def test_the_grids_nodes_are_sampled_when_first_heard_as_the_whole_grid_would_be():
    """A new episode samples only the cells its relative-covariance table's poses hear;
    stepping samples the cells the microphones enter. Every sampled node is the value of
    the grid sampled whole (``reflection_grid``), to float32 rounding; the others stay
    NaN."""
    world = _world("paper-positioning", n=8)
    nodes = world._grid.shape[1]
    sampled = np.isfinite(world._grid).sum(axis=1)
    assert np.all(sampled > 0) and np.all(sampled < 0.2 * nodes)
    law_cmd = np.column_stack([np.full(world.n, 0.3), np.full(world.n, 0.4)])
    for _ in range(60):
        world.step(law_cmd)
    later = np.isfinite(world._grid).sum(axis=1)
    assert np.all(later > sampled) and np.all(later < nodes)
    t = world._tables()
    nx, ny = world._grid_shape
    for i in range(world.n):
        r = int(world.room[i])
        whole = np.zeros(nx * ny, dtype=np.float32)
        fk.reflection_grid(world.source[i], *world._fxy[i], world.mics.height, world.par[i], r,
                           t.acoef, t.inv_dmax[r], t.coh, t.imt, t.pairs, t.npair[r],
                           world._coef, world._kbar, nx, ny, whole)  # fmt: skip
        got = world._grid[i]
        seen = np.isfinite(got)
        assert np.all(whole > 0)  # every node hears reflections
        np.testing.assert_allclose(got[seen], whole[seen], rtol=1e-6)
