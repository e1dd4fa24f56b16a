"""Ground-truth pose of every LGPR frame (thesis 5.6.3).

RTK-GPS poses (100 Hz) are interpolated at the LGPR frame times (126 Hz): positions linearly,
orientations by Slerp through ``src.geometry.poses`` so yaw crossing +-pi interpolates the short
way round. The GPS pose is taken as the vehicle pose (the INS reports at the vehicle reference).

Frames outside the GPS time span cannot be interpolated. ``outside="error"`` (default) raises a
GroundedFormatError; ``outside="flag"`` returns NaN poses for them and adds an ``in_span``
column (1.0 inside, 0.0 outside).
"""

from __future__ import annotations

import numpy as np

from src.data.grounded.csvio import Table
from src.data.grounded.errors import GroundedFormatError
from src.geometry.poses import interpolate_poses
from src.geometry.rotations import rpy_from_quat

POSE_COLUMNS = ("frame_id", "timestamp", "x", "y", "z", "roll", "pitch", "yaw")


def ground_truth_poses(lgpr_index: Table, gps: Table, outside: str = "error") -> Table:
    """Pose table (POSE_COLUMNS [+ in_span]) with one row per row of ``lgpr_index``."""
    if outside not in ("error", "flag"):
        raise ValueError(f"outside must be 'error' or 'flag', got {outside!r}")
    t_frames = lgpr_index["timestamp"]
    t_gps = gps["timestamp"]
    if len(gps) < 2:
        raise GroundedFormatError(gps.source, f"{len(gps)} GPS rows", expected="at least 2 rows to interpolate")
    inside = (t_frames >= t_gps[0]) & (t_frames <= t_gps[-1])
    if outside == "error" and not np.all(inside):
        n_out = int(np.count_nonzero(~inside))
        first = int(np.flatnonzero(~inside)[0])
        raise GroundedFormatError(
            lgpr_index.source, f"{n_out} LGPR frames (first: frame_id {int(lgpr_index['frame_id'][first])} at "
            f"t={t_frames[first]:.6f}) lie outside the GPS span [{t_gps[0]:.6f}, {t_gps[-1]:.6f}] of {gps.source}",
            line=lgpr_index.line0 + first, field="timestamp",
            expected="frame timestamps within the GPS time span (or outside='flag')")
    xyz = np.stack([gps["utm_x"], gps["utm_y"], gps["utm_z"]], axis=1)
    quat = np.stack([gps["qx"], gps["qy"], gps["qz"], gps["qw"]], axis=1)
    poses = np.full((len(lgpr_index), 6), np.nan)
    if np.any(inside):
        pos, q = interpolate_poses(t_frames[inside], t_gps, xyz, quat)
        roll, pitch, yaw = rpy_from_quat(q)
        poses[inside] = np.column_stack([pos, roll, pitch, yaw])
    cols = POSE_COLUMNS
    arr = np.column_stack([lgpr_index["frame_id"], t_frames, poses])
    if outside == "flag":
        cols = cols + ("in_span",)
        arr = np.column_stack([arr, inside.astype(np.float64)])
    return Table(cols, arr, lgpr_index.source, lgpr_index.line0)
