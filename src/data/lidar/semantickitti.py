"""Reader for real SemanticKITTI scans: ``.bin`` (float32 x, y, z, remission) and ``.label`` (thesis 3.4.2).

Road = SemanticKITTI {40 road, 44 parking, 60 lane-marking}; every other class is not road
(sidewalk 48, terrain 72, vegetation 70, cars, buildings, ...), 0 unlabelled and 1 outlier are
unknown and not scored. KITTI scans have no laser id and drop non-returns; both are recovered
from the point angles (``src.data.lidar.range_image``): the missing cells of the 64 x 2048
range image are appended as non-returns (zeros, unknown label), as our HDL-64 world writes them.

Bad files (ARCHITECTURE.md "Errors and safety") raise LidarFormatError naming the file: a size
that is not whole 16-byte rows, coordinates that are not finite or lie beyond
``scan.MAX_RANGE_M``, remission outside KITTI's [0, 1] (the real scans hold 0 .. 0.99), points
that sit at the sensor (median range below MIN_MEDIAN_RANGE_M: zeros, or a text file), a file of
float64 rows (its size is a multiple of 16 too; named as such), and a ``.label`` file with another
number of entries than the scan has points.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from src.utils.config import ConfigError
from src.data.lidar.errors import LidarFormatError, record_count
from src.data.lidar.labels import read_label_file
from src.data.lidar.scan import Scan, intensity_problem, point_problem, road_labels
from src.data.lidar.range_image import azimuth_columns, missing_cells, recover_rings


MIN_MEDIAN_RANGE_M = 0.5   # ours: a real scan's points are metres away (KITTI's nearest are ~1.3 m); a scan
                           # whose median point sits at the sensor is zeros or text read as float32


def _problem(points: np.ndarray) -> str | None:
    problem = point_problem(points[:, :3]) or intensity_problem(points[:, 3], "remission")
    if problem is None:
        median = float(np.median(np.linalg.norm(points[:, :3].astype(np.float64), axis=1)))
        if median < MIN_MEDIAN_RANGE_M:
            problem = (f"median point range {median:.3g} m: the points sit at the sensor (zeros, or not float32 "
                       f"rows); expected a scan whose median range is at least {MIN_MEDIAN_RANGE_M:g} m")
    return problem


def read_bin(path: str | Path) -> np.ndarray:
    """(N, 4) float32 x, y, z, remission of a KITTI .bin file; LidarFormatError naming the file for
    a size that is not whole rows, an empty scan, coordinates that are not finite or beyond
    ``scan.MAX_RANGE_M``, remission outside [0, 1], points at the sensor, or a file of float64 rows."""
    path = Path(path)
    record_count(path, 16, "scan file", "float32 x, y, z, remission rows")
    try:
        points = np.fromfile(path, dtype="<f4").reshape(-1, 4)
    except (OSError, ValueError) as exc:
        raise LidarFormatError(f"{path}: cannot be read ({exc}); expected float32 x, y, z, remission rows") from exc
    problem = _problem(points)
    if problem is not None:
        # float64 rows have a 16-byte-multiple size too, but read as float32 their low words are noise
        if len(points) % 2 == 0 and len(points):
            as64 = np.fromfile(path, dtype="<f8").reshape(-1, 4)
            if _problem(as64) is None:
                raise LidarFormatError(f"{path}: holds float64 x, y, z, remission rows ({len(as64)} points read as "
                                       "float64 are plausible, as float32 they are not: "
                                       f"{problem}); expected float32 rows")
        raise LidarFormatError(f"{path}: {problem}")
    return points


def read_semantickitti(bin_path: str | Path, label_path: str | Path | None = None, n_lasers: int = 64,
                       n_columns: int = 2048, add_non_returns: bool = True) -> Scan:
    """A SemanticKITTI scan as a Scan with recovered rings (and non-returns appended after the real points)."""
    for name, value in (("n_lasers", n_lasers), ("n_columns", n_columns)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise ConfigError(f"read_semantickitti: {name}={value!r}; expected a positive integer")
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
