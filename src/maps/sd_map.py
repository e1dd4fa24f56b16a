"""The SD topometric map M = {V, E} of thesis 3.3.1 in a planar (UTM) frame.

Nodes are the graph's decision points: intersections (degree >= 3), terminals (degree 1) and
joints (degree 2, kept only where the road's attributes change). Edges are road centreline
polylines between two nodes with the attributes an SD map carries: name, highway class, lanes per
direction, speed limit, one-way. Coordinates are metres in a local frame: UTM (``epsg``) minus
``origin`` so that float64 keeps millimetres.

This module is format-free (readers live next to it) so that an HD map type can share it later.
It also holds the physical limits every map reader and ``validate`` check (ARCHITECTURE.md "Errors
and safety"): a value beyond them cannot be a real road, so it is refused, never clipped.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from src.maps.components import UnionFind
from src.maps.errors import MapFormatError

MAX_LANES = 16            # ours: lanes of one way (all directions); the widest real roads carry about 14
MAX_SPEED_KMH = 200.0     # ours: above every posted limit (the highest are 160 km/h); 'none' is no limit
MAX_ABS_COORD_M = 1e7     # ours: local-frame metres; a UTM zone is < 1e6 m wide, so beyond this is a unit or parse error


@dataclass(frozen=True)
class SDNode:
    id: int
    xy: np.ndarray            # (2,) metres, local frame
    kind: str                 # 'intersection' | 'terminal' | 'joint'
    osm_id: int = -1


@dataclass(frozen=True)
class SDEdge:
    id: int
    u: int                    # node id at polyline[0]
    v: int                    # node id at polyline[-1]
    polyline: np.ndarray      # (N >= 2, 2) metres, local frame
    name: str = ""
    highway: str = "unclassified"
    lanes_forward: int = 1    # lanes in the u -> v direction
    lanes_backward: int = 1   # lanes in the v -> u direction (0 when one-way)
    speed_limit_mps: float | None = None
    oneway: bool = False      # True: only u -> v may be driven
    osm_way_id: int = -1

    @property
    def length(self) -> float:
        return float(np.sum(np.linalg.norm(np.diff(self.polyline, axis=0), axis=1)))


@dataclass
class SDMap:
    nodes: dict[int, SDNode]
    edges: list[SDEdge]
    epsg: int = 0
    origin: np.ndarray = field(default_factory=lambda: np.zeros(2))   # UTM (easting, northing) of local (0, 0)
    source: str = ""

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        where = self.source or "SDMap"
        if not self.edges:
            raise MapFormatError(f"{where}: no road edges (expected at least one drivable way)")
        for e in self.edges:
            if e.u not in self.nodes or e.v not in self.nodes:
                raise MapFormatError(f"{where}: edge {e.id} references missing node {e.u} or {e.v}")
            p = np.asarray(e.polyline)
            if p.ndim != 2 or p.shape[1] != 2 or len(p) < 2 or not np.all(np.isfinite(p)):
                raise MapFormatError(f"{where}: edge {e.id} polyline has shape {p.shape}; expected finite (N>=2, 2)")
            if np.abs(p).max() > MAX_ABS_COORD_M:
                raise MapFormatError(f"{where}: edge {e.id} polyline reaches {np.abs(p).max():.3g} m; expected local "
                                     f"coordinates within +-{MAX_ABS_COORD_M:g} m")
            for name in ("lanes_forward", "lanes_backward"):
                n = getattr(e, name)
                if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 0 <= n <= MAX_LANES:
                    raise MapFormatError(f"{where}: edge {e.id} {name} = {n!r}; expected an integer 0..{MAX_LANES}")
            v = e.speed_limit_mps
            if v is not None and not (np.isfinite(v) and 0.0 < v <= MAX_SPEED_KMH / 3.6):
                raise MapFormatError(f"{where}: edge {e.id} speed_limit_mps = {v!r}; expected None or "
                                     f"0 < v <= {MAX_SPEED_KMH / 3.6:.1f} m/s ({MAX_SPEED_KMH:g} km/h)")

    # ---- queries ---------------------------------------------------------------------------
    def edge(self, edge_id: int) -> SDEdge:
        return self.edges[edge_id]

    def bounds(self, margin: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        pts = np.concatenate([e.polyline for e in self.edges])
        return pts.min(axis=0) - margin, pts.max(axis=0) + margin

    def total_length(self) -> float:
        return float(sum(e.length for e in self.edges))

    def degree(self) -> dict[int, int]:
        deg = {n: 0 for n in self.nodes}
        for e in self.edges:
            deg[e.u] += 1
            deg[e.v] += 1
        return deg

    def components(self) -> list[set[int]]:
        """Connected components as node-id sets (direction ignored), largest first."""
        uf = UnionFind(self.nodes)
        for e in self.edges:
            uf.union(e.u, e.v)
        return uf.components()

    def largest_component(self) -> SDMap:
        keep = self.components()[0]
        edges = [e for e in self.edges if e.u in keep]
        return self.subset(edges)

    def subset(self, edges: list[SDEdge]) -> SDMap:
        """A map of the given edges, renumbered 0..n-1, with only the nodes they use."""
        used = {n for e in edges for n in (e.u, e.v)}
        new_edges = [replace(e, id=i) for i, e in enumerate(edges)]
        return SDMap({n: self.nodes[n] for n in used}, new_edges, self.epsg, self.origin.copy(), self.source)

    def transformed(self, x: float, y: float, theta: float) -> SDMap:
        """The map moved by the rigid transform (rotate by theta, then translate by (x, y))."""
        c, s = np.cos(theta), np.sin(theta)
        rot = np.array([[c, -s], [s, c]])
        t = np.array([x, y])
        nodes = {k: replace(n, xy=rot @ n.xy + t) for k, n in self.nodes.items()}
        edges = [replace(e, polyline=e.polyline @ rot.T + t) for e in self.edges]
        return SDMap(nodes, edges, self.epsg, self.origin.copy(), self.source)

    def sample_points(self, step: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        """Points every ``step`` metres along every edge and the edge id of each."""
        pts, ids = [], []
        for e in self.edges:
            p = resample_polyline(e.polyline, step)
            pts.append(p)
            ids.append(np.full(len(p), e.id))
        return np.concatenate(pts), np.concatenate(ids)


def resample_polyline(poly: np.ndarray, step: float) -> np.ndarray:
    """Points at arc-length spacing <= ``step`` along ``poly``, keeping both ends."""
    poly = np.asarray(poly, dtype=float)
    seg = np.linalg.norm(np.diff(poly, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] <= 0:
        return poly[:1].copy()
    n = max(int(np.ceil(s[-1] / step)), 1)
    q = np.linspace(0.0, s[-1], n + 1)
    return np.stack([np.interp(q, s, poly[:, 0]), np.interp(q, s, poly[:, 1])], axis=1)
