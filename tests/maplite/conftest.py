"""Shared fixtures of the MapLite tests: small known maps built in memory."""

from pathlib import Path

import numpy as np
import pytest

from src.maps.sd_map import SDEdge, SDMap, SDNode

REAL = Path(__file__).resolve().parents[3] / "shared" / "data" / "real"


def make_map(nodes: dict, edges: list, oneway=()) -> SDMap:
    """nodes {id: (x, y)}, edges [(u, v)] straight polylines."""
    n = {k: SDNode(k, np.asarray(v, dtype=float), "joint") for k, v in nodes.items()}
    e = [SDEdge(i, u, v, np.array([nodes[u], nodes[v]], dtype=float), oneway=(i in oneway),
                lanes_backward=0 if i in oneway else 1) for i, (u, v) in enumerate(edges)]
    return SDMap(n, e, source="test")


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
