"""Driving (lanes, wander, speed, body motion) and the recorded sensors of a synthetic run."""

import numpy as np
import pytest

from src.geometry.angles import angle_diff
from src.geometry.rotations import yaw_from_quat
from src.sim.lgpr.routes import default_routes
from src.sim.lgpr.vehicle import SensorParams, VehicleParams, drive, lane_offsets, record


@pytest.fixture(scope="module")
def routes():
    return default_routes(("urban", "highway"), 170.0)


def _lateral_offset(route, traj, direction=1):
    """Signed offset of the trajectory from the centreline, + left of the driving direction."""
    from scipy.spatial import cKDTree

    _, idx = cKDTree(route.xy).query(np.c_[traj.x, traj.y])
    h = route.heading[idx] + (0.0 if direction == 1 else np.pi)
    d = np.c_[traj.x, traj.y] - route.xy[idx]
    return -np.sin(h) * d[:, 0] + np.cos(h) * d[:, 1]


@pytest.mark.parametrize("lane, direction, want", [("right", 1, -1.75), ("left", 1, 1.75), ("center", 1, 0.0),
                                                   ("right", -1, -1.75)])
def test_lanes_and_wander(routes, lane, direction, want):
    traj = drive(routes[0], lane, direction, "urban", VehicleParams(), np.random.default_rng(3))
    off = _lateral_offset(routes[0], traj, direction)[100:-100]
    assert np.mean(off) == pytest.approx(want, abs=0.12)
    assert 0.03 < np.std(off) < 0.3  # human wander, slow
    assert np.max(np.abs(np.diff(off))) < 0.01  # at 500 Hz: smooth


def test_opposite_directions_in_mirrored_lanes_share_the_strip(routes):
    a = drive(routes[0], "right", 1, "urban", VehicleParams(), np.random.default_rng(1))
    b = drive(routes[0], "left", -1, "urban", VehicleParams(), np.random.default_rng(2))
    assert np.mean(_lateral_offset(routes[0], a)[100:-100]) == pytest.approx(
        np.mean(_lateral_offset(routes[0], b)[100:-100]), abs=0.35)


def test_changing_lanes_visits_several_lanes_smoothly():
    s = np.arange(0.0, 400.0, 0.25)
    off = lane_offsets(s, "changing", VehicleParams(), np.random.default_rng(0))
    levels = {round(v, 2) for v in off if abs(v - round(v / 1.75) * 1.75) < 1e-9}
    assert len(levels) >= 2
    assert np.max(np.abs(np.diff(off))) < 3.5 * 1.875 / 25.0 * 0.25 * 1.05  # quintic changes over >= 25 m
    with pytest.raises(ValueError, match="lane"):
        lane_offsets(s, "middle", VehicleParams(), np.random.default_rng(0))


def test_speed_profile_road_type_and_curves(routes):
    p = VehicleParams()
    urban = drive(routes[0], "right", 1, "urban", p, np.random.default_rng(0))
    fast = drive(routes[1], "right", 1, "highway", p, np.random.default_rng(0))
    assert urban.v.max() < 9.0 * 1.2 and fast.v.max() > urban.v.max()
    assert urban.v[0] < urban.v.max()  # rolling start, then accelerate
    a_lat = urban.v ** 2 * np.abs(urban.curvature)
    assert np.percentile(a_lat, 99) <= p.lateral_accel_mps2 * 1.15  # slows for curves
    assert np.abs(np.gradient(urban.v, urban.t)).max() < 3.0
    roll = np.degrees(urban.roll)
    assert 0.1 < np.abs(roll).max() < 4.0


def test_recording_streams(routes):
    route = routes[0]
    rng = np.random.default_rng(5)
    traj = drive(route, "right", 1, "urban", VehicleParams(), rng)
    t0 = 1.6e9
    rec = record(traj, route, "urban", t0, 1.10, SensorParams(), rng)
    # rates: GPS 100 Hz, LGPR 126 Hz, inside the GPS span
    assert np.allclose(np.diff(rec.gps[:, 0]), 0.01, atol=1e-5)
    assert np.allclose(np.diff(rec.lgpr_t), 1.0 / 126.0, atol=1e-5)
    assert rec.gps[0, 0] < rec.lgpr_t[0] and rec.lgpr_t[-1] < rec.gps[-1, 0]
    assert rec.gps.shape[1] == 17 and rec.imu.shape[1] == 11 and rec.encoder.shape[1] == 3 and rec.odom.shape[1] == 8
    # RTK truth: ~2 cm from the true vehicle origin
    tx = np.interp(rec.gps[:, 0] - t0, traj.t, traj.x)
    ty = np.interp(rec.gps[:, 0] - t0, traj.t, traj.y)
    err = np.hypot(rec.gps[:, 4] - tx, rec.gps[:, 5] - ty)
    assert 0.005 < np.sqrt(np.mean(err ** 2)) < 0.06
    assert np.allclose(np.linalg.norm(rec.gps[:, 7:11], axis=1), 1.0)
    # LGPR unit GPS: metre-level error about the array centre, slowly varying
    cx = rec.lgpr_pose["x"] - 1.10 * np.cos(rec.lgpr_pose["yaw"])
    cy = rec.lgpr_pose["y"] - 1.10 * np.sin(rec.lgpr_pose["yaw"])
    e = np.hypot(rec.lgpr_gps[:, 0] - cx, rec.lgpr_gps[:, 1] - cy)
    assert 0.2 < np.sqrt(np.mean(e ** 2)) < 5.0
    assert np.max(np.abs(np.diff(rec.lgpr_gps[:, 0] - cx))) < 0.01
    # encoders: total distance close to the driven length, with a scale error
    mean_wheel = 0.5 * (rec.encoder[-1, 1] + rec.encoder[-1, 2])
    assert mean_wheel == pytest.approx(traj.length_m, rel=0.02)
    assert np.all(np.diff(rec.encoder[:, 1]) >= 0)
    # IMU: gravity on z, yaw close to truth
    assert np.mean(rec.imu[:, 3]) == pytest.approx(9.8, abs=0.2)
    yaw_true = np.interp(rec.imu[:, 0] - t0, traj.t, traj.yaw)
    assert np.max(np.abs(angle_diff(yaw_from_quat(rec.imu[:, 7:11]), yaw_true))) < 0.05
    # odom: starts at the origin facing +x, drifts only a little over the run
    assert np.allclose(rec.odom[0, 1:4], 0.0)
    yaw0 = traj.yaw[0]
    c, s = np.cos(yaw0), np.sin(yaw0)
    end = np.array([traj.x[-1] - traj.x[0], traj.y[-1] - traj.y[0]])
    end_local = np.array([c * end[0] + s * end[1], -s * end[0] + c * end[1]])
    assert np.linalg.norm(rec.odom[-1, 1:3] - end_local) < 0.05 * traj.length_m


def test_lgpr_gps_error_process():
    from src.sim.lgpr.vehicle import lgpr_gps_error

    t = np.arange(0.0, 30.0, 1.0 / 126.0)
    runs = [lgpr_gps_error(np.random.default_rng(k), t, 1.2, 40.0, 2.0) for k in range(300)]
    e = np.stack(runs)                                           # (runs, N, 2)
    r = np.linalg.norm(e, axis=-1)
    assert r.max() < 2.0                                         # bounded by the receiver's class
    assert 1.0 < np.sqrt(np.mean(r ** 2)) < 1.25                 # ~1.2 m horizontal RMS (slightly less: the bound)
    assert abs(np.mean(e[..., 0])) < 0.1 and abs(np.mean(e[..., 1])) < 0.1
    assert np.max(np.abs(np.diff(e, axis=1))) < 0.01             # smooth at 126 Hz
    # slowly varying: a run's error changes little over its ~20 s, but runs differ
    assert np.median(np.ptp(r, axis=1)) < 0.8 and np.std(r[:, 0]) > 0.4
    np.testing.assert_array_equal(runs[3], lgpr_gps_error(np.random.default_rng(3), t, 1.2, 40.0, 2.0))  # seeded
    assert np.all(lgpr_gps_error(np.random.default_rng(0), t, 0.0, 40.0, 2.0) == 0.0)
    with pytest.raises(ValueError, match="lgpr_gps_error_max_m"):
        lgpr_gps_error(np.random.default_rng(0), t, 1.2, 40.0, 0.0)
