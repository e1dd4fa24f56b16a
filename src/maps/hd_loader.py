"""Open any HD map file the project reads (thesis 4.3.1 HD map model), choosing the reader by content.

Lanelet2 maps are OSM-XML (root ``<osm>`` holding ``type=lanelet`` relations); CommonRoad
scenarios have root ``<commonRoad>``. The root element is read from the file's first bytes, so the
file extension does not matter (Lanelet2 maps are often named .osm, CommonRoad ones .xml).
"""

from __future__ import annotations

import re
from pathlib import Path

from src.maps.errors import MapFormatError, check_map_file
from src.maps.hd_map import HDMap

_HEAD_BYTES = 4096


def sniff_root(path: Path) -> str | None:
    """Name of the first XML element in the file, or None when the start is not XML."""
    try:
        with open(path, "rb") as f:
            head = f.read(_HEAD_BYTES).decode("utf-8", errors="replace")
    except OSError as exc:
        raise MapFormatError(f"{path}: cannot be read ({exc}); expected a Lanelet2 .osm or CommonRoad .xml map") from exc
    head = re.sub(r"<\?.*?\?>|<!--.*?-->|<!DOCTYPE[^>]*>", "", head, flags=re.DOTALL)
    m = re.match(r"\s*<([A-Za-z_][\w.\-:]*)", head)
    return m.group(1) if m else None


def load_hd_map(path, **kwargs) -> HDMap:
    """Read a Lanelet2 OSM or CommonRoad XML map into an HDMap (kwargs go to the reader)."""
    path = Path(path)
    check_map_file(path, "a Lanelet2 .osm or CommonRoad .xml map")
    root = sniff_root(path)
    if root == "osm":
        from src.maps.lanelet2_reader import read_lanelet2
        return read_lanelet2(path, **kwargs)
    if root == "commonRoad":
        from src.maps.commonroad_reader import read_commonroad
        return read_commonroad(path, **kwargs)
    found = f"root element <{root}>" if root else "no XML element at the start"
    raise MapFormatError(f"{path}: {found}; expected a Lanelet2 map (<osm> with lanelet relations) "
                         "or a CommonRoad scenario (<commonRoad>)")
