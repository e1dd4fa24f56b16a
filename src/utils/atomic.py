"""Atomic file writes (ARCHITECTURE.md "Errors and safety"): a reader sees the old file or the new one, never half.

Every writer of a file that another part of the project reads writes a temporary file in the same
directory, flushes it to disk and renames it over the final path with ``os.replace`` (atomic on
POSIX within one file system). A process killed mid-write leaves at most a hidden ``.<name>.*.tmp``
file, never a truncated final file.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path


@contextlib.contextmanager
def atomic_open(path: Path | str, mode: str = "wb", **open_kw):
    """Open a temporary file beside ``path`` for writing; on a clean exit it replaces ``path``.

    ``mode`` is ``"wb"`` or ``"w"`` (text; ``open_kw`` such as ``newline`` / ``encoding`` pass
    through). On an exception the temporary file is removed and ``path`` is left as it was.
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_open: mode {mode!r}; expected 'w' or 'wb'")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, mode, **open_kw) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def atomic_write_bytes(path: Path | str, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_open(path, "wb") as fh:
        fh.write(data)


def atomic_write_text(path: Path | str, text: str, encoding: str = "utf-8") -> None:
    """Write ``text`` to ``path`` atomically."""
    atomic_write_bytes(path, text.encode(encoding))


def publish(tmp: Path | str, path: Path | str) -> None:
    """Flush ``tmp`` (a complete file written by a library under its own name, beside ``path``)
    to disk and rename it over ``path``: the last step of ``atomic_open`` for such writers."""
    fd = os.open(tmp, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
    os.replace(tmp, path)
