"""Reading a whole file with the failures of the file system turned into the caller's project error.

Readers of every format (GROUNDED CSVs, DZT, ...) refuse a missing file, a directory in its place
or an unreadable one with their own error class naming the file (ARCHITECTURE.md "Errors and
safety"); this is the one place that maps the OS errors to those messages.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable


def read_bytes(path: Path | str, error: Callable[[Path, str], Exception], missing: str = "file is missing") -> bytes:
    """The bytes of ``path``; ``error(path, problem)`` builds the exception raised when it cannot be read."""
    path = Path(path)
    try:
        return path.read_bytes()
    except FileNotFoundError:
        raise error(path, missing) from None
    except IsADirectoryError:
        raise error(path, "is a directory, not a file") from None
    except PermissionError:
        raise error(path, "cannot be read (permission denied)") from None
    except OSError as e:
        raise error(path, f"cannot be read ({e.strerror or e})") from None
