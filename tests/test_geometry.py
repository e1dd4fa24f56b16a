"""Known-answer tests of the shared geometry helpers (angles, rotations, pose interpolation, UTM)."""

import numpy as np
import pytest

from src.geometry.angles import angle_diff, interp_angle, wrap_to_pi
from src.geometry.poses import interpolate_pose2d, interpolate_poses
from src.geometry.rotations import quat_from_rpy, rpy_from_quat, yaw_from_quat
from src.geometry.utm import lonlat_to_utm, utm_epsg, utm_to_lonlat


def test_wrap_and_diff():
    assert wrap_to_pi(3 * np.pi / 2) == pytest.approx(-np.pi / 2)
    assert wrap_to_pi(-3 * np.pi / 2) == pytest.approx(np.pi / 2)
    assert angle_diff(np.deg2rad(179), np.deg2rad(-179)) == pytest.approx(np.deg2rad(-2))
    np.testing.assert_allclose(wrap_to_pi(np.array([0.0, 2 * np.pi, 7.0])), [0.0, 0.0, 7.0 - 2 * np.pi], atol=1e-12)


def test_interp_angle_crosses_seam_through_pi():
    t = np.array([0.0, 1.0])
    yaw = np.deg2rad([170.0, -170.0])
    mid = interp_angle(0.5, t, yaw)
    assert abs(abs(mid) - np.pi) < 1e-9  # through 180 deg, not through 0


def test_rpy_quaternion_round_trip():
    rng = np.random.default_rng(0)
    r, p, y = rng.uniform(-0.5, 0.5, 20), rng.uniform(-0.5, 0.5, 20), rng.uniform(-np.pi, np.pi, 20)
    q = quat_from_rpy(r, p, y)
    assert q.shape == (20, 4)
    r2, p2, y2 = rpy_from_quat(q)
    np.testing.assert_allclose(angle_diff(y2, y), 0, atol=1e-12)
    np.testing.assert_allclose(r2, r, atol=1e-12)
    np.testing.assert_allclose(p2, p, atol=1e-12)
    # pure yaw of 90 deg: (0, 0, sin 45, cos 45) in (qx, qy, qz, qw) order
    np.testing.assert_allclose(quat_from_rpy(0, 0, np.pi / 2)[0], [0, 0, np.sqrt(0.5), np.sqrt(0.5)], atol=1e-12)
    assert yaw_from_quat(quat_from_rpy(0, 0, 1.0))[0] == pytest.approx(1.0)


def test_interpolate_poses_gps_to_lgpr_rate_with_yaw_wrap():
    t = np.arange(0, 1.0001, 0.01)  # 100 Hz
    yaw = wrap_to_pi(np.pi - 0.2 + 0.4 * t)  # crosses +-pi at t = 0.5
    xyz = np.stack([10 * t, 2 * t, np.zeros_like(t)], axis=1)
    tq = np.arange(0, 1.0, 1 / 126)
    pos, quat = interpolate_poses(tq, t, xyz, quat_from_rpy(0, 0, yaw))
    np.testing.assert_allclose(pos[:, 0], 10 * tq, atol=1e-9)
    np.testing.assert_allclose(angle_diff(yaw_from_quat(quat), np.pi - 0.2 + 0.4 * tq), 0, atol=1e-6)
    x, y, yaw2 = interpolate_pose2d(tq, t, xyz[:, 0], xyz[:, 1], yaw)
    np.testing.assert_allclose(angle_diff(yaw2, np.pi - 0.2 + 0.4 * tq), 0, atol=1e-9)


def test_interpolate_poses_rejects_bad_times():
    q = quat_from_rpy(np.zeros(3), np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match="strictly increasing"):
        interpolate_poses([0.5], [0.0, 1.0, 1.0], np.zeros((3, 3)), q)
    with pytest.raises(ValueError, match="leave the sampled span"):
        interpolate_poses([2.0], [0.0, 1.0, 1.5], np.zeros((3, 3)), q)


def test_utm_round_trip_karlsruhe():
    lon, lat = 8.4037, 49.0069
    assert utm_epsg(lon, lat) == 32632
    e, n, epsg = lonlat_to_utm(lon, lat)
    assert 450_000 < float(e) < 470_000 and 5_420_000 < float(n) < 5_440_000
    lon2, lat2 = utm_to_lonlat(e, n, epsg)
    assert float(lon2) == pytest.approx(lon, abs=1e-9) and float(lat2) == pytest.approx(lat, abs=1e-9)
