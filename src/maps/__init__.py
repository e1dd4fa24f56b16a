"""Road maps: the SD (OpenStreetMap-style) topometric map of thesis 3.3.1, the HD lane-level map of
thesis 4.3.1, and their readers."""

from src.maps.errors import MapFormatError
from src.maps.hd_map import (
    HDIntersection,
    HDLane,
    HDMap,
    HDRoad,
    HDSection,
    HDSegment,
)
from src.maps.osm_reader import read_osm
from src.maps.sd_map import SDEdge, SDMap, SDNode

__all__ = [
    "HDIntersection",
    "HDLane",
    "HDMap",
    "HDRoad",
    "HDSection",
    "HDSegment",
    "MapFormatError",
    "SDEdge",
    "SDMap",
    "SDNode",
    "derive_sd_map",
    "grid_coordinates",
    "load_hd_map",
    "rasterize_labels",
    "rasterize_road_mask",
    "read_commonroad",
    "read_lanelet2",
    "read_osm",
]


def __getattr__(name):
    # Readers and derived products import lanelet2 / cv2; load them on first use so that
    # `import src.maps` stays light for the SD-map users.
    if name == "read_lanelet2":
        from src.maps.lanelet2_reader import read_lanelet2
        return read_lanelet2
    if name == "read_commonroad":
        from src.maps.commonroad_reader import read_commonroad
        return read_commonroad
    if name == "load_hd_map":
        from src.maps.hd_loader import load_hd_map
        return load_hd_map
    if name == "derive_sd_map":
        from src.maps.hd_to_sd import derive_sd_map
        return derive_sd_map
    if name in ("rasterize_labels", "rasterize_road_mask", "grid_coordinates"):
        from src.maps import hd_raster
        return getattr(hd_raster, name)
    raise AttributeError(f"module 'src.maps' has no attribute {name!r}")
