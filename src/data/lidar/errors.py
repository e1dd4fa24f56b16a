"""The error raised for malformed lidar files (ARCHITECTURE.md "Errors and safety"): it names the file and the
expected form; and the size check of the fixed-record binary files (.bin scans, .label files)."""

from __future__ import annotations

from pathlib import Path

from src.utils.errors import MapliteError


class LidarFormatError(MapliteError, ValueError):
    """A lidar scan or label file that cannot be read as documented."""


def record_count(path: Path, record_bytes: int, what: str, expected: str) -> int:
    """Records in the binary file ``path`` of ``record_bytes`` each; LidarFormatError when the file
    is missing or a directory (``what`` names it) or its size is not a whole number of records
    (``expected`` says what a record is)."""
    path = Path(path)
    if path.is_dir():
        raise LidarFormatError(f"{path}: is a directory, not a {what} (expected {expected})")
    if not path.is_file():
        raise LidarFormatError(f"{path}: {what} not found")
    size = path.stat().st_size
    if size % record_bytes:
        raise LidarFormatError(f"{path}: {size} bytes is not a multiple of {record_bytes}; expected {expected}")
    return size // record_bytes
