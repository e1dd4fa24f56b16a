"""The five features of thesis 3.3.2 and the range-image recovery they rely on."""

import numpy as np
import pytest

from src.runtime.maplite.perception.road_features import (
    FEATURE_NAMES,
    expand_one_hot,
    local_variance,
    road_features,
)
from src.data.lidar.range_image import azimuth_columns, missing_cells, recover_rings


def _ring_scan(n_lasers=8, n_columns=360, rough=0.0, seed=0):
    """A synthetic organised scan of flat ground, rings stored one after another like KITTI."""
    rng = np.random.default_rng(seed)
    az = np.pi - (np.arange(n_columns) + 0.5) * 2 * np.pi / n_columns
    rows = []
    for r in range(n_lasers):
        dist = 5.0 + 2.0 * (n_lasers - 1 - r)  # ring 0 = top laser, farthest on flat ground
        z = -1.7 + rough * rng.standard_normal(n_columns)
        rows.append(np.stack([dist * np.cos(az), dist * np.sin(az), z], 1))
    return np.concatenate(rows).astype(np.float32), np.repeat(np.arange(n_lasers), n_columns).astype(np.int16)


def test_variance_is_larger_on_rough_surfaces():
    xyz, ring = _ring_scan(n_columns=2048)
    rough, _ = _ring_scan(n_columns=2048, rough=0.1)
    ret = np.ones(len(xyz), bool)
    flat_v = local_variance(xyz, ring, ret, 8, 2048, (1, 5))
    rough_v = local_variance(rough, ring, ret, 8, 2048, (1, 5))
    assert np.median(rough_v) > 3 * np.median(flat_v)
    # exact value for one window: 5 neighbours along the ring
    i = 3 * 2048 + 100
    nb = xyz[i - 2:i + 3].astype(np.float64)
    assert flat_v[i] == pytest.approx(np.mean(np.sum((nb - nb.mean(0)) ** 2, 1)), rel=1e-4)
    # a window across rings: 3 x 3 neighbours (rings clamp at the top/bottom laser)
    wide = local_variance(xyz, ring, ret, 8, 2048, (3, 3))
    nb = xyz[[k * 2048 + c for k in (2, 3, 4) for c in (99, 100, 101)]].astype(np.float64)
    assert wide[i] == pytest.approx(np.mean(np.sum((nb - nb.mean(0)) ** 2, 1)), rel=1e-4)


def test_non_returns_get_zero_features_and_the_flag():
    xyz, ring = _ring_scan()
    ret = np.ones(len(xyz), bool)
    ret[::7] = False
    xyz[~ret] = 0
    f = road_features(xyz, np.full(len(xyz), 0.3, np.float32), ring, ret, 8, 360)
    assert f.shape == (len(xyz), len(FEATURE_NAMES)) and f.dtype == np.float32
    assert np.all(f[~ret, :3] == 0) and np.all(f[~ret, 3] == 1) and np.all(f[ret, 3] == 0)
    assert np.array_equal(f[:, 4], ring)
    e = expand_one_hot(f, 8)
    assert e.shape == (len(xyz), 12) and np.all(e[:, 4:].sum(1) == 1) and e[5 * 360, 4 + 5] == 1


def test_rings_recovered_from_scan_order_and_azimuth():
    xyz, ring = _ring_scan(n_lasers=64, n_columns=500)
    start = 123  # KITTI scans start mid-turn
    xyz = np.roll(xyz.reshape(64, 500, 3), -start, axis=1).reshape(-1, 3)
    assert np.array_equal(recover_rings(xyz, 64), ring)


def test_rings_fall_back_to_elevation_when_shuffled():
    xyz, ring = _ring_scan(n_lasers=16, n_columns=100)
    perm = np.random.default_rng(0).permutation(len(xyz))
    got = recover_rings(xyz[perm], 16)
    assert np.mean(got == ring[perm]) > 0.95


def test_missing_cells_are_the_non_returns():
    xyz, ring = _ring_scan(n_lasers=4, n_columns=64)
    keep = np.ones(len(xyz), bool)
    keep[[5, 70, 200]] = False
    r, c = missing_cells(ring[keep], azimuth_columns(xyz[keep], 64), 4, 64)
    assert sorted(r * 64 + c) == [5, 70, 200]
