"""Reading the project's small JSON files with errors that name the file and field (ARCHITECTURE.md "Errors and safety").

The MapLite prior (src/runtime/maplite2/hdmap/prior.py) and saved HD map posteriors
(src/runtime/maplite2/hdmap/persist.py) are JSON objects that start with a ``format`` name and a
``version``; both readers share the file opening and the header check here. numpy-free and
torch-free, so the car-side code may use it.
"""

from __future__ import annotations

import json
from pathlib import Path


def read_json_file(path, error: type[Exception], expected: str, missing_hint: str = ""):
    """Parse ``path``; ``error`` names the file when it is missing or not JSON (``expected`` says what it should be)."""
    path = Path(path)
    if path.is_dir():
        raise error(f"{path}: is a directory; expected {expected} (a JSON file)")
    if not path.is_file():
        raise error(f"{path}: no such file (expected {expected}{'; ' + missing_hint if missing_hint else ''})")
    try:
        return json.loads(path.read_bytes().decode("utf-8"))
    except UnicodeDecodeError as err:
        raise error(f"{path}: not UTF-8 text (byte {err.start}); expected {expected}") from None
    except json.JSONDecodeError as err:
        raise error(f"{path}: not JSON ({err}); expected {expected}") from None
    except RecursionError:
        raise error(f"{path}: JSON nested too deeply to be {expected}") from None
    except OSError as err:
        raise error(f"{path}: unreadable ({err.strerror or err}); expected {expected}") from None


def check_header(data, where: str, fmt: str, version: int, error: type[Exception], version_note: str = "") -> None:
    """``data`` must be a JSON object whose ``format`` is ``fmt`` and ``version`` is ``version``."""
    def bad(fld, got, want):
        return error(f"{where}: field '{fld}' is {got!r}; expected {want}")

    if not isinstance(data, dict):
        raise bad("<root>", type(data).__name__, "a JSON object")
    if data.get("format") != fmt:
        raise bad("format", data.get("format"), repr(fmt))
    if data.get("version") != version:
        raise bad("version", data.get("version"), f"{version}{version_note}")
