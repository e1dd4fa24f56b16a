"""Pose interpolation in time (thesis 5.6.3: GPS at 100 Hz interpolated at LGPR times, 126 Hz).

Positions are interpolated linearly, orientations by spherical linear interpolation (which wraps
correctly across +-pi by construction). The single implementation used by the GROUNDED ground
truth, the simulator and the runtime.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from src.geometry.angles import interp_angle


def _check_times(t: np.ndarray) -> None:
    if t.ndim != 1 or t.size < 2:
        raise ValueError(f"need at least two sample times, got shape {t.shape}")
    if not np.all(np.diff(t) > 0):
        raise ValueError("sample times must be strictly increasing")


def interpolate_poses(t_query, t, xyz, quat, extrapolate: bool = False):
    """Interpolate 3-D poses sampled at ``t`` to ``t_query``.

    Args:
        t_query: (M,) query times.
        t: (N,) strictly increasing sample times.
        xyz: (N, 3) positions.
        quat: (N, 4) orientations (qx, qy, qz, qw).
        extrapolate: if False, queries outside [t[0], t[-1]] raise ValueError; if True they are
            clamped to the end poses.

    Returns:
        (M, 3) positions and (M, 4) quaternions.
    """
    t = np.asarray(t, dtype=float)
    tq = np.atleast_1d(np.asarray(t_query, dtype=float))
    _check_times(t)
    if not extrapolate and (tq.min() < t[0] or tq.max() > t[-1]):
        raise ValueError(
            f"query times [{tq.min():.3f}, {tq.max():.3f}] leave the sampled span [{t[0]:.3f}, {t[-1]:.3f}]"
        )
    tq_c = np.clip(tq, t[0], t[-1])
    xyz = np.asarray(xyz, dtype=float)
    pos = np.stack([np.interp(tq_c, t, xyz[:, k]) for k in range(3)], axis=1)
    rot = Slerp(t, Rotation.from_quat(np.asarray(quat, dtype=float)))(tq_c)
    return pos, rot.as_quat()


def interpolate_pose2d(t_query, t, x, y, yaw):
    """Planar version: linear x, y and wrap-aware yaw. Returns (x, y, yaw) arrays."""
    t = np.asarray(t, dtype=float)
    _check_times(t)
    tq = np.asarray(t_query, dtype=float)
    return np.interp(tq, t, x), np.interp(tq, t, y), interp_angle(tq, t, yaw)
