"""PCD scans with road labels: the on-disk format of the synthetic lidar world (thesis 3.3.2).

A scan is an organised binary PCD (pypcd4), ``height`` = 64 rings, ``width`` = azimuth columns,
fields ``x y z intensity`` (float32), ``ring`` (uint16, 0 = top laser) and ``returned`` (uint8, 0
for a non-return, whose x, y, z, intensity are 0), the fields a Velodyne driver publishes plus the
non-return flag. Labels sit beside it in a SemanticKITTI ``.label`` file (see ``labels.py``).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from src.data.lidar.errors import LidarFormatError
from src.data.lidar.labels import read_label_file
from src.data.lidar.scan import Scan, check_points, road_labels

FIELDS = ("x", "y", "z", "intensity", "ring", "returned")
TYPES = (np.float32, np.float32, np.float32, np.float32, np.uint16, np.uint8)


def write_scan_pcd(path: str | Path, xyz: np.ndarray, intensity: np.ndarray, ring: np.ndarray, returned: np.ndarray,
                   width: int, height: int) -> None:
    """Write an organised binary PCD atomically (``width * height`` points, ring-major)."""
    from pypcd4 import Encoding, PointCloud

    path = Path(path)
    if len(xyz) != width * height:
        raise ValueError(f"{path}: {len(xyz)} points, expected width*height = {width * height}")
    cloud = PointCloud.from_points(
        [xyz[:, 0], xyz[:, 1], xyz[:, 2], intensity, ring.astype(np.uint16), returned.astype(np.uint8)], FIELDS, TYPES
    )
    cloud.metadata.width, cloud.metadata.height = int(width), int(height)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as fp:
        cloud.save(fp, encoding=Encoding.BINARY_COMPRESSED)
    os.replace(tmp, path)


def read_scan_pcd(path: str | Path, label_path: str | Path | None = None) -> Scan:
    """Read a scan PCD (and its .label file) into a Scan; LidarFormatError names the file on bad input."""
    from pypcd4 import PointCloud

    path = Path(path)
    if not path.is_file():
        raise LidarFormatError(f"{path}: PCD file not found")
    try:
        cloud = PointCloud.from_path(path)
    except Exception as exc:  # pypcd4 raises assorted parse errors
        raise LidarFormatError(f"{path}: not a readable PCD file ({exc})") from exc
    missing = [f for f in ("x", "y", "z", "intensity") if f not in cloud.fields]
    if missing:
        raise LidarFormatError(f"{path}: PCD has no field(s) {missing}; expected fields {list(FIELDS)}")
    data = {f: cloud.numpy((f,))[:, 0] for f in cloud.fields}
    xyz = np.stack([data["x"], data["y"], data["z"]], axis=1).astype(np.float32)
    returned = data["returned"].astype(bool) if "returned" in data else np.ones(len(xyz), dtype=bool)
    check_points(path, xyz, returned)
    if "ring" in data:
        ring = data["ring"].astype(np.int16)
    else:
        from src.data.lidar.range_image import recover_rings

        ring = recover_rings(xyz)
    label = (road_labels(read_label_file(label_path, len(xyz))) if label_path is not None
             else np.full(len(xyz), -1, dtype=np.int8))
    return Scan(xyz, data["intensity"].astype(np.float32), ring, returned, label, source=str(path))
