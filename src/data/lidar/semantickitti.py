"""Reader for real SemanticKITTI scans: ``.bin`` (float32 x, y, z, remission) and ``.label`` (thesis 3.4.2).

Road = SemanticKITTI {40 road, 44 parking, 60 lane-marking}; every other class is not road
(sidewalk 48, terrain 72, vegetation 70, cars, buildings, ...), 0 unlabelled and 1 outlier are
unknown and not scored. KITTI scans have no laser id and drop non-returns; both are recovered
from the point angles (``src.data.lidar.range_image``): the missing cells of the 64 x 2048
range image are appended as non-returns (zeros, unknown label), as our HDL-64 world writes them.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from src.data.lidar.errors import record_count
from src.data.lidar.labels import read_label_file
from src.data.lidar.scan import Scan, check_points, road_labels
from src.data.lidar.range_image import azimuth_columns, missing_cells, recover_rings


def read_bin(path: str | Path) -> np.ndarray:
    """(N, 4) float32 x, y, z, remission of a KITTI .bin file."""
    path = Path(path)
    record_count(path, 16, "scan file", "float32 x, y, z, remission rows")
    points = np.fromfile(path, dtype="<f4").reshape(-1, 4)
    check_points(path, points[:, :3])
    return points


def read_semantickitti(bin_path: str | Path, label_path: str | Path | None = None, n_lasers: int = 64,
                       n_columns: int = 2048, add_non_returns: bool = True) -> Scan:
    """A SemanticKITTI scan as a Scan with recovered rings (and non-returns appended after the real points)."""
    points = read_bin(bin_path)
    xyz, remission = points[:, :3].copy(), points[:, 3].copy()
    semantic = read_label_file(label_path, len(points)) if label_path is not None else None
    ring = recover_rings(xyz, n_lasers)
    label = road_labels(semantic) if semantic is not None else np.full(len(xyz), -1, dtype=np.int8)
    returned = np.ones(len(xyz), dtype=bool)
    if add_non_returns:
        miss_ring, _ = missing_cells(ring, azimuth_columns(xyz, n_columns), n_lasers, n_columns)
        m = len(miss_ring)
        xyz = np.concatenate([xyz, np.zeros((m, 3), np.float32)])
        remission = np.concatenate([remission, np.zeros(m, np.float32)])
        ring = np.concatenate([ring, miss_ring])
        returned = np.concatenate([returned, np.zeros(m, bool)])
        label = np.concatenate([label, np.full(m, -1, np.int8)])
    return Scan(xyz, remission, ring, returned, label, source=str(bin_path))
