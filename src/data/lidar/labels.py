"""SemanticKITTI-style ``.label`` files: one uint32 per point, semantic class in the low 16 bits.

Both the real SemanticKITTI scans and the synthetic lidar world use this format (the world writes
SemanticKITTI class ids), so one reader and one road mapping serve both (see ``scan.road_labels``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from src.data.lidar.errors import LidarFormatError, record_count
from src.utils.atomic import atomic_write_bytes


def read_label_file(path: str | Path, n_points: int) -> np.ndarray:
    """Semantic classes (uint16) of a .label file that must hold exactly ``n_points`` entries."""
    path = Path(path)
    n_labels = record_count(path, 4, "label file", "uint32 labels")
    if n_labels != n_points:
        raise LidarFormatError(f"{path}: {n_labels} labels for a scan of {n_points} points; expected one per point")
    return (np.fromfile(path, dtype="<u4") & 0xFFFF).astype(np.uint16)


def write_label_file(path: str | Path, semantic: np.ndarray) -> None:
    """Write uint32 labels (instance id 0) atomically."""
    atomic_write_bytes(Path(path), np.ascontiguousarray(semantic, dtype="<u4").tobytes())
