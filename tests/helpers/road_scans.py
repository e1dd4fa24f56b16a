"""Labelled ground scans around a pose on a known SD map, for the topometric registration tests
(thesis 3.3.3): the road label is "within half a road width of the centreline", with some flipped."""

import numpy as np

from src.geometry.se2 import transform_points
from src.runtime.maplite.localization.road_distance_map import RoadDistanceMap

_FINE = {}   # the last map's fine distance map: building it is the slow part of a scan


def scan_at(true_pose, sd_map, rng, n=3000, half_width=3.0, flip=0.05):
    """Labelled ground points around ``true_pose``: road within half_width of the map's centreline."""
    if id(sd_map) not in _FINE:
        _FINE.clear()
        _FINE[id(sd_map)] = RoadDistanceMap(sd_map, cell=0.1)
    r = rng.uniform(2, 30, n)
    a = rng.uniform(-np.pi, np.pi, n)
    local = np.stack([r * np.cos(a), r * np.sin(a)], 1)
    world = transform_points(true_pose, local)
    d = _FINE[id(sd_map)].lookup(world)
    labels = (d < half_width) ^ (rng.uniform(size=n) < flip)
    return local, labels
