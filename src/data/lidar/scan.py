"""One lidar scan with per-point road labels, as every reader returns it (thesis 3.3.2, 3.4.2).

Road is SemanticKITTI's {40 road, 44 parking, 60 lane-marking}; every other class is not road
(sidewalk, terrain, vegetation, vehicles, ...), and 0 unlabelled / 1 outlier are unknown. The
same mapping applies to the synthetic world, which writes SemanticKITTI class ids.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from src.data.lidar.errors import LidarFormatError

ROAD_CLASSES = (40, 44, 60)
UNKNOWN_CLASSES = (0, 1)
MAX_RANGE_M = 1000.0   # ours: a point farther from the sensor is a decoding error (the HDL-64E reaches 120 m)
MAX_INTENSITY = 1.0    # KITTI remission and our world's intensity are reflectances in [0, 1]


def road_labels(semantic: np.ndarray) -> np.ndarray:
    """SemanticKITTI classes -> int8 labels: 1 road, 0 not road, -1 unknown (unlabelled, outlier)."""
    out = np.isin(semantic, ROAD_CLASSES).astype(np.int8)
    out[np.isin(semantic, UNKNOWN_CLASSES)] = -1
    return out


@dataclass
class Scan:
    xyz: np.ndarray        # (N, 3) float32 sensor frame; zeros for non-returns
    intensity: np.ndarray  # (N,) float32 in [0, 1]
    ring: np.ndarray       # (N,) int16 laser id, 0 = top
    returned: np.ndarray   # (N,) bool, False for non-returns
    label: np.ndarray      # (N,) int8: 1 road, 0 not road, -1 unknown
    source: str = ""

    def __len__(self) -> int:
        return len(self.xyz)

    @property
    def scored(self) -> np.ndarray:
        """Points that count in the metrics: returned and labelled (non-returns have no true surface point)."""
        return self.returned & (self.label >= 0)


def point_problem(xyz: np.ndarray, returned: np.ndarray | None = None) -> str | None:
    """What makes ``xyz`` impossible as a scan (empty, non-finite, beyond MAX_RANGE_M), or None."""
    if len(xyz) == 0 or (returned is not None and not returned.any()):
        return "empty scan (no returned points); expected at least one point"
    bad = ~np.isfinite(xyz).all(axis=1)
    if bad.any():
        return (f"{int(bad.sum())} points with NaN or infinite x/y/z (first at index {int(np.argmax(bad))}); "
                "expected finite coordinates (non-returns are flagged, not NaN)")
    far = (np.abs(xyz) > MAX_RANGE_M).any(axis=1)
    if far.any():
        i = int(np.argmax(far))
        xyz_i = ", ".join(f"{float(v):.6g}" for v in xyz[i])
        return (f"{int(far.sum())} points beyond {MAX_RANGE_M:g} m of the sensor (first at index {i}: "
                f"({xyz_i})); expected x/y/z in metres within the lidar's range")
    return None


def intensity_problem(values: np.ndarray, field: str = "intensity") -> str | None:
    """What makes ``values`` impossible as reflectances (non-finite, outside [0, MAX_INTENSITY]), or None."""
    bad = ~(np.isfinite(values) & (values >= 0.0) & (values <= MAX_INTENSITY))
    if bad.any():
        i = int(np.argmax(bad))
        return (f"{int(bad.sum())} points with {field} NaN, negative or above {MAX_INTENSITY:g} (first at index "
                f"{i}: {float(values[i])!r}); expected a reflectance in [0, {MAX_INTENSITY:g}]")
    return None


def check_points(path: str | Path, xyz: np.ndarray, returned: np.ndarray | None = None,
                 intensity: np.ndarray | None = None, field: str = "intensity") -> None:
    """Raise LidarFormatError naming ``path`` for an empty scan, non-finite coordinates or points
    beyond MAX_RANGE_M; with ``intensity``, also for reflectances outside [0, MAX_INTENSITY]."""
    problem = point_problem(xyz, returned)
    if problem is None and intensity is not None:
        problem = intensity_problem(intensity, field)
    if problem is not None:
        raise LidarFormatError(f"{path}: {problem}")
