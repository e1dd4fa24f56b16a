"""Range-image geometry of a spinning lidar scan: laser ids, azimuth columns, missing returns (thesis 3.3.2).

The five road features need each point's laser (ring) and a neighbourhood in the scan's range
image (64 rings x ``n_columns`` azimuth bins). Scans from our HDL-64 world carry the ring; KITTI
/ SemanticKITTI scans do not, and drop non-returns. Both are recovered from the point angles:

- rings: a KITTI scan is stored laser by laser, each a full turn of azimuth starting at the
  same azimuth, so the ring is the number of full turns of (unwrapped) azimuth travelled since
  the first point. If that does not give a plausible count (points not in scan order), the
  rings are elevation quantiles instead.
- non-returns: the cells of the 64 x n_columns range image that hold no point.
Numpy only (runs on the car).
"""

from __future__ import annotations

import numpy as np


def azimuth_columns(xyz: np.ndarray, n_columns: int) -> np.ndarray:
    """Column of each point: azimuth from +pi downwards in ``n_columns`` bins (one Velodyne turn)."""
    az = np.arctan2(xyz[:, 1], xyz[:, 0])
    col = ((np.pi - az) * (n_columns / (2 * np.pi))).astype(np.int64)
    return np.clip(col, 0, n_columns - 1)


def recover_rings(xyz: np.ndarray, n_lasers: int = 64, start_margin_deg: float = 0.25) -> np.ndarray:
    """Laser id (0 = first ring in scan order, the top laser for KITTI) of each point, int16."""
    n = len(xyz)
    if n == 0:
        return np.zeros(0, dtype=np.int16)
    az = np.arctan2(xyz[:, 1], xyz[:, 0])
    step = np.diff(az)
    small = step[np.abs(step) < 0.1]
    direction = -1.0 if len(small) and np.median(small) < 0 else 1.0
    # azimuth travelled since the first point: every ring is one more full turn (jitter at the
    # +-pi seam and back-steps of a few points are absorbed by the unwrapping)
    travelled = np.unwrap(direction * az) - direction * az[0] + np.radians(start_margin_deg)
    ring = np.floor(travelled / (2 * np.pi)).astype(np.int64)
    turns = ring.max() - ring.min() + 1
    in_scan_order = len(small) >= 0.9 * len(step)
    if in_scan_order and n_lasers // 2 <= turns <= n_lasers + 1:
        return np.clip(ring - ring.min(), 0, n_lasers - 1).astype(np.int16)
    # not in scan order: equal-count elevation bins, top first
    elevation = np.arctan2(xyz[:, 2], np.hypot(xyz[:, 0], xyz[:, 1]))
    rank = np.empty(n, dtype=np.int64)
    rank[np.argsort(-elevation, kind="stable")] = np.arange(n)
    return (rank * n_lasers // n).astype(np.int16)


def missing_cells(ring: np.ndarray, col: np.ndarray, n_lasers: int, n_columns: int) -> tuple[np.ndarray, np.ndarray]:
    """(ring, column) of the range-image cells that hold no return: the scan's non-returns."""
    occupied = np.zeros(n_lasers * n_columns, dtype=bool)
    occupied[ring.astype(np.int64) * n_columns + col] = True
    empty = np.flatnonzero(~occupied)
    return (empty // n_columns).astype(np.int16), (empty % n_columns).astype(np.int64)
