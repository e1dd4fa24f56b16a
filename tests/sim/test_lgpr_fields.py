"""Procedural field primitives: unit variance, correlation length, continuity, no periodicity."""

import numpy as np

from src.sim.lgpr.fields import CellPoints, LatticeField, bspline_weights


def test_bspline_weights_partition_unity():
    w = bspline_weights(np.linspace(0, 1, 50, endpoint=False))
    assert np.allclose(w.sum(axis=1), 1.0)
    assert np.all(w >= 0)


def test_lattice_field_statistics_and_correlation():
    f = LatticeField(0.2, 4, np.random.default_rng(0))
    rng = np.random.default_rng(1)
    x = 460000 + rng.uniform(0, 500, 40000)
    y = 5430000 + rng.uniform(0, 500, 40000)
    v = f(x, y)
    assert v.shape == (40000, 4) and v.dtype == np.float32
    assert np.allclose(v.var(axis=0), 1.0, atol=0.08)
    for d, want in ((0.05, 0.95), (0.3, 0.18)):
        r = np.mean(v * f(x + d, y)) / v.var()
        assert abs(r - want) < 0.06
    # components are independent
    c = np.corrcoef(v.T)
    assert np.max(np.abs(c - np.eye(4))) < 0.05


def test_lattice_field_is_deterministic_continuous_and_not_periodic():
    f = LatticeField(0.2, 3, np.random.default_rng(0))
    x = np.linspace(460000, 460010, 5001)
    y = np.full_like(x, 5430000.0)
    v = f(x, y)
    assert np.array_equal(v, f(x, y))
    assert np.max(np.abs(np.diff(v, axis=0))) < 0.05  # 2 mm steps -> tiny changes
    # translate by lattice-aligned amounts: no repetition
    far = f(x + 2 ** 16 * 0.2, y)
    assert abs(np.corrcoef(v[:, 0], far[:, 0])[0, 1]) < 0.2


def test_cell_points_near_finds_every_point_within_the_radius():
    pts = CellPoints(1.0, 3, 2, np.random.default_rng(0))
    rng = np.random.default_rng(1)
    x = 100.0 + rng.uniform(0, 5, 200)
    y = 200.0 + rng.uniform(0, 5, 200)
    q, h2, attr = pts.near(x, y, 0.9)
    assert np.all(h2 < 0.81) and attr.shape == (q.size, 2)
    # brute force over all points of a 9 x 9 m area
    dx, dy, all_attr = pts.cells(np.array([102.5]), np.array([202.5]))  # 3x3 cells around (102.5, 202.5)
    big = CellPoints(1.0, 3, 2, np.random.default_rng(0))
    grid = [(gx, gy) for gx in np.arange(98.5, 108.0, 3.0) for gy in np.arange(198.5, 208.0, 3.0)]
    px, py = [], []
    for gx, gy in grid:
        ddx, ddy, _ = big.cells(np.array([gx]), np.array([gy]))
        px.append(gx + ddx.ravel())
        py.append(gy + ddy.ravel())
    px, py = np.unique(np.round(np.c_[np.concatenate(px), np.concatenate(py)], 9), axis=0).T
    for i in range(0, 200, 17):
        want = np.sum((px - x[i]) ** 2 + (py - y[i]) ** 2 < 0.81)
        assert np.sum(q == i) == want
    assert np.all((all_attr >= 0) & (all_attr < 1))
    import pytest

    with pytest.raises(ValueError, match="radius"):
        pts.near(x, y, 1.5)
