"""WGS84 longitude/latitude <-> UTM conversion (thesis 5.4.3 uses UTM for LGPR fixes).

Uses pyproj; transformers are cached per zone because building one is slow.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from pyproj import Transformer


def utm_epsg(lon: float, lat: float) -> int:
    """EPSG code of the UTM zone containing (lon, lat)."""
    zone = int((float(lon) + 180.0) // 6.0) % 60 + 1
    return (32600 if lat >= 0 else 32700) + zone


@lru_cache(maxsize=16)
def _transformer(src: str, dst: str) -> Transformer:
    return Transformer.from_crs(src, dst, always_xy=True)


def lonlat_to_utm(lon, lat, epsg: int | None = None):
    """Return (easting, northing, epsg). The zone is taken from the first point unless given."""
    lon = np.asarray(lon, dtype=float)
    lat = np.asarray(lat, dtype=float)
    if epsg is None:
        epsg = utm_epsg(float(np.ravel(lon)[0]), float(np.ravel(lat)[0]))
    e, n = _transformer("EPSG:4326", f"EPSG:{epsg}").transform(lon, lat)
    return np.asarray(e), np.asarray(n), epsg


def utm_to_lonlat(easting, northing, epsg: int):
    """Return (lon, lat) in degrees for UTM coordinates in zone ``epsg``."""
    lon, lat = _transformer(f"EPSG:{epsg}", "EPSG:4326").transform(
        np.asarray(easting, dtype=float), np.asarray(northing, dtype=float)
    )
    return np.asarray(lon), np.asarray(lat)
