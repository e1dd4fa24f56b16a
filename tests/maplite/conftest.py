"""Shared fixtures of the MapLite tests: small known maps built in memory (tests/helpers/sd_maps.py)."""

import pytest

from src.maps.sd_map import SDMap
from tests.helpers.sd_maps import make_map


@pytest.fixture
def grid_map() -> SDMap:
    """3 x 3 grid, 100 m spacing: node id = 3 * row + col at (100 col, 100 row)."""
    nodes = {3 * r + c: (100.0 * c, 100.0 * r) for r in range(3) for c in range(3)}
    edges = [(3 * r + c, 3 * r + c + 1) for r in range(3) for c in range(2)]
    edges += [(3 * r + c, 3 * (r + 1) + c) for r in range(2) for c in range(3)]
    return make_map(nodes, edges)


@pytest.fixture
def straight_map() -> SDMap:
    return make_map({0: (-200.0, 0.0), 1: (200.0, 0.0)}, [(0, 1)])
