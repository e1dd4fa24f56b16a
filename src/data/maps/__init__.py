"""Road maps: the SD (OpenStreetMap-style) topometric map of thesis 3.3.1 and its readers."""

from src.data.maps.errors import MapFormatError
from src.data.maps.osm_reader import read_osm
from src.data.maps.sd_map import SDEdge, SDMap, SDNode

__all__ = ["MapFormatError", "SDEdge", "SDMap", "SDNode", "read_osm"]
