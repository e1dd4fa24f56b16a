"""Conversions between quaternions (qx, qy, qz, qw) and roll/pitch/yaw (thesis 6.4.2 GPS/IMU rows).

Thin wrappers around ``scipy.spatial.transform.Rotation`` (intrinsic z-y'-x'' yaw-pitch-roll,
the ROS convention) so that the quaternion order and Euler convention are fixed in one place.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def quat_from_rpy(roll, pitch, yaw) -> np.ndarray:
    """(N,) roll, pitch, yaw -> (N, 4) quaternions in (qx, qy, qz, qw) order."""
    r, p, y = np.broadcast_arrays(np.atleast_1d(roll), np.atleast_1d(pitch), np.atleast_1d(yaw))
    return Rotation.from_euler("ZYX", np.stack([y, p, r], axis=-1).astype(float)).as_quat()


def rpy_from_quat(quat) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(N, 4) quaternions (qx, qy, qz, qw) -> roll, pitch, yaw arrays of shape (N,)."""
    q = np.atleast_2d(np.asarray(quat, dtype=float))
    ypr = Rotation.from_quat(q).as_euler("ZYX")
    return ypr[:, 2], ypr[:, 1], ypr[:, 0]


def yaw_from_quat(quat) -> np.ndarray:
    """Yaw (rotation about z) of (N, 4) quaternions in (qx, qy, qz, qw) order."""
    return rpy_from_quat(quat)[2]
