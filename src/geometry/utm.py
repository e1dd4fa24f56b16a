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


# ours: UTM is used up to about 1 degree past a zone's +-3 degree edge before its scale error
# (~0.1 % at the edge, growing with the square of the distance) makes metres wrong
ZONE_MARGIN_DEG = 1.0


def check_in_zone(lon, lat, epsg: int, where: str = "points", margin_deg: float = ZONE_MARGIN_DEG) -> None:
    """Raise ValueError naming ``where`` if any (lon, lat) lies outside UTM zone ``epsg`` (its
    +-3 degree band plus ``margin_deg``, latitudes -80..84, the zone's hemisphere)."""
    lon = np.ravel(np.asarray(lon, dtype=float))
    lat = np.ravel(np.asarray(lat, dtype=float))
    zone, south = int(epsg) % 100, int(epsg) // 100 == 327
    meridian = -183.0 + 6.0 * zone
    dlon = (lon - meridian + 180.0) % 360.0 - 180.0
    bad = (np.abs(dlon) > 3.0 + margin_deg) | (lat < -80.0) | (lat > 84.0)
    bad |= (lat > margin_deg) if south else (lat < -margin_deg)
    if bad.any():
        raise ValueError(
            f"{where}: {int(bad.sum())} of {len(lon)} points (lon {lon.min():.3f}..{lon.max():.3f}, lat "
            f"{lat.min():.3f}..{lat.max():.3f}) lie outside UTM zone {zone}{'S' if south else 'N'} (EPSG:{epsg}, "
            f"central meridian {meridian:g} deg, +-3 deg plus {margin_deg:g}); expected a map inside one UTM zone")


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
