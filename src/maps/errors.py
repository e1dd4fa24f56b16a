"""The one error type of the map readers: names the file, the element/field and the expected form
(ARCHITECTURE.md "Errors and safety"); and the file check every map reader starts with."""

from __future__ import annotations

from pathlib import Path

from src.utils.errors import MapliteError


class MapFormatError(MapliteError, ValueError):
    """A map file or map object that cannot be used, with the reason and where it is."""


def check_map_file(path: Path, expected: str) -> None:
    """MapFormatError naming ``path`` when it is missing or not a regular file (a directory);
    ``expected`` says what it should be (e.g. "an OSM .osm, .osm.bz2 or .osm.pbf extract")."""
    if path.is_dir():
        raise MapFormatError(f"{path}: is a directory, not a file (expected {expected})")
    if not path.is_file():
        raise MapFormatError(f"{path}: no such file (expected {expected})")
