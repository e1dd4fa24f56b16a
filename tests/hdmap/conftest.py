"""Fixtures of the HD map model tests: known-answer HD maps (a straight two-way road, a 4-way
crossroads; tests/helpers/hd_maps.py) and fits of the real train maps of the BEV world."""

import pytest

from tests.helpers.hd_maps import crossroads_map, straight_two_way_road
from tests.helpers.paths import need
from tests.helpers.real_maps import TRAIN_MAPS


@pytest.fixture
def straight_road():
    """Lanes 1 (right), 2 forward along +x, lane 3 back along -x; x from -50 to 50."""
    return straight_two_way_road()


@pytest.fixture
def crossroads():
    """Four two-way arms meeting at (0, 0); the intersection is the four straight-through lanes."""
    return crossroads_map()


@pytest.fixture(scope="session")
def train_fits():
    """Fits of the BEV world's train maps against their SD maps (perturb_m 8, seed 0), loaded once."""
    from src.maps.hd_loader import load_hd_map
    from src.maps.hd_to_sd import derive_sd_map
    from src.runtime.maplite2.hdmap.fit import fit_hd_map

    out = {}
    for name, path in TRAIN_MAPS.items():
        hd = load_hd_map(need(path))
        out[name] = (hd, fit_hd_map(hd, derive_sd_map(hd, 8.0, seed=0), name=name))
    return out
