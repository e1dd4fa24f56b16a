"""Small known SD maps built in memory for the MapLite tests (thesis 3.3.1) and the HD map model's
(thesis 4.3.1)."""

import numpy as np

from src.maps.sd_map import SDEdge, SDMap, SDNode


def make_map(nodes: dict, edges: list, oneway=()) -> SDMap:
    """nodes {id: (x, y)}, edges [(u, v)] straight polylines."""
    n = {k: SDNode(k, np.asarray(v, dtype=float), "joint") for k, v in nodes.items()}
    e = [SDEdge(i, u, v, np.array([nodes[u], nodes[v]], dtype=float), oneway=(i in oneway),
                lanes_backward=0 if i in oneway else 1) for i, (u, v) in enumerate(edges)]
    return SDMap(n, e, source="test")


def y_sd() -> SDMap:
    """A 3-way node at (0, 0) with a joint on one arm where the lane count changes."""
    nodes = {0: SDNode(0, np.zeros(2), "intersection"), 1: SDNode(1, np.array([80.0, 0.0]), "terminal"),
             2: SDNode(2, np.array([0.0, 70.0]), "terminal"), 3: SDNode(3, np.array([-40.0, -5.0]), "joint"),
             4: SDNode(4, np.array([-90.0, -5.0]), "terminal")}
    edges = [SDEdge(0, 0, 1, np.array([[0, 0], [40, 3], [80, 0.0]]), lanes_forward=1, lanes_backward=1),
             SDEdge(1, 2, 0, np.array([[0, 70], [0, 0.0]]), lanes_forward=2, lanes_backward=0, oneway=True),
             SDEdge(2, 0, 3, np.array([[0, 0], [-40, -5.0]]), lanes_forward=1, lanes_backward=1),
             SDEdge(3, 3, 4, np.array([[-40, -5], [-90, -5.0]]), lanes_forward=2, lanes_backward=2)]
    return SDMap(nodes, edges, source="y")
