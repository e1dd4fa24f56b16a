"""Topometric registration (thesis 3.3.3, Eq. 3.1-3.2) and its distance transform: known answers."""

import numpy as np
import pytest

from src.runtime.maplite.localization.road_distance_map import RoadDistanceMap
from src.geometry.se2 import between, compose, inverse, to_frame, transform_points
from src.runtime.maplite.localization.registration import (
    RegistrationParams,
    TopometricRegistration,
    scan_neg_log_likelihood,
)
from tests.helpers.road_scans import scan_at
from tests.helpers.sd_maps import make_map


def l_map():
    """An L-shaped road: east along y = 0, then north along x = 100 (registration needs a corner
    to fix the along-road position; on a straight road the odometry prior holds it)."""
    return make_map({0: (-100.0, 0.0), 1: (100.0, 0.0), 2: (100.0, 150.0)}, [(0, 1), (1, 2)])


def test_distance_map_known_answer(straight_map):
    dm = RoadDistanceMap(straight_map, cell=0.5)
    d = dm.lookup(np.array([[0.0, 3.0], [50.0, -10.0], [0.0, 0.0], [1e5, 0.0]]))
    assert d[0] == pytest.approx(3.0, abs=0.5) and d[1] == pytest.approx(10.0, abs=0.5)
    assert d[2] < 0.5 and d[3] == dm.outside


def test_linearised_sigmoid_likelihood():
    # road point on the centreline: P = 1 -> cost 0; off-road point there: P = 0 -> floored
    cost = scan_neg_log_likelihood(np.array([0.0, 0.0, 6.0, 1.5]), np.array([True, False, False, True]), 3.0, 0.05)
    assert cost == pytest.approx(0 - np.log(0.05) - np.log(1.0) - np.log(0.5))


def test_recovers_offset_near_corner():
    m = l_map()
    dm = RoadDistanceMap(m)
    rng = np.random.default_rng(1)
    true = np.array([85.0, 0.5, 0.0])
    prior = compose(true, [-1.2, 0.9, 0.03])          # the estimate before this scan is off
    reg = TopometricRegistration(dm, prior, RegistrationParams(b_odom=1.0), seed=0)
    for _ in range(4):
        pts, lab = scan_at(true, m, rng)
        res = reg.update([0.0, 0.0, 0.0], pts, lab)
    assert res.status == "ok"
    # lateral and heading are pinned by the road; along it only the cross road 15 m ahead helps
    assert abs(res.pose[1] - true[1]) < 0.3 and abs(res.pose[2] - true[2]) < 0.02
    assert abs(res.pose[0] - true[0]) < 0.75


def test_map_rmse_reduced_against_odometry_drift():
    """Dead reckoning with a heading bias drifts; registration keeps the map within ~0.5 m."""
    m = l_map()
    dm = RoadDistanceMap(m)
    rng = np.random.default_rng(2)
    true = np.array([-60.0, 0.0, 0.0])
    reg = TopometricRegistration(dm, true, seed=0)
    odo = true.copy()
    err_reg, err_odo = [], []
    for k in range(150):                                # 1 m steps east then round the corner
        step = np.array([1.0, 0.0, 0.0]) if true[0] < 100 - 1e-9 or true[2] > 1.5 else np.array([0.0, 0.0, np.pi / 2])
        new_true = compose(true, step) if step[2] == 0 else np.array([100.0, 0.0, np.pi / 2])
        delta = between(true, new_true) + np.array([0.0, 0.0, 0.004])   # gyro bias
        true = new_true
        odo = compose(odo, delta)
        pts, lab = scan_at(true, m, rng)
        reg.update(delta, pts, lab)
        err_reg.append(np.hypot(*(reg.pose[:2] - true[:2])))
        err_odo.append(np.hypot(*(odo[:2] - true[:2])))
    assert np.mean(err_odo) > 3.0
    assert np.mean(err_reg) < 0.15 * np.mean(err_odo)


def test_empty_all_offroad_and_divergent_scans_fall_back():
    m = l_map()
    reg = TopometricRegistration(RoadDistanceMap(m), [0.0, 0.0, 0.0], seed=0)
    r = reg.update([1.0, 0.0, 0.0], np.zeros((0, 2)), np.zeros(0, bool))
    assert r.status == "no_road_points" and r.pose == pytest.approx([1.0, 0.0, 0.0])
    pts = np.random.default_rng(0).uniform(-20, 20, (500, 2))
    r = reg.update([1.0, 0.0, 0.0], pts, np.zeros(500, bool))
    assert r.status == "no_road_points" and r.pose == pytest.approx([2.0, 0.0, 0.0])
    # a scan of a road 15 m north (far beyond the search): registration must not jump there
    lab = np.abs(pts[:, 1] - 15.0) < 3.0
    r = reg.update([0.0, 0.0, 0.0], pts, lab)
    assert r.status == "diverged" and r.pose == pytest.approx([2.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="labels"):
        reg.update([0.0, 0.0, 0.0], pts, lab[:10])


def test_se2_round_trip():
    a, b = np.array([1.0, 2.0, 0.5]), np.array([-3.0, 0.5, -2.0])
    assert compose(a, between(a, b)) == pytest.approx(b)
    assert compose(a, inverse(a)) == pytest.approx([0, 0, 0], abs=1e-12)
    p = np.array([[1.0, 1.0], [5.0, -2.0]])
    assert to_frame(a, transform_points(a, p)) == pytest.approx(p)


def test_cost_table_matches_exact_likelihood():
    from src.runtime.maplite.localization.registration import _scan_cost_fast

    rng = np.random.default_rng(0)
    d = rng.uniform(0, 8, (5, 300)).astype(np.float32)
    lab = rng.uniform(size=300) < 0.5
    exact = scan_neg_log_likelihood(d, lab, 3.0, 0.05)
    assert _scan_cost_fast(d, lab[None], 3.0, 0.05) == pytest.approx(exact, rel=0.02)
