"""Collapse an HD map to the SD map of the same area, with OSM-like geometric errors (thesis 4.3.1).

MapLite 2.0 estimates the HD map from an SD prior whose topology is right but whose centrelines
can be off by about 10 m (thesis 4.3.1, "SD Map Model"). For BEV worlds rendered from real HD
maps (thesis 4.4.1) the SD prior is made here:
- every HD intersection (and lane-less junction) becomes one node at its polygon centroid;
- every road becomes edges along its centreline (between the two directions' lanes, the middle of
  the segment when one-way), split at joint nodes where the lane counts change, so that each
  edge carries one lanes_forward / lanes_backward / oneway like an OSM way; edges reaching an
  intersection are extended to its node; free road ends become terminal nodes;
- the geometry is then moved by one smooth random displacement field applied to every vertex
  and node alike, so the topology (and the edge-node incidence) is untouched.

The field is a Gaussian random field with squared-exponential correlation of length
``correlation_length_m``, drawn with random Fourier features, and scaled so that the largest
displacement over the map equals ``perturb_m`` (0 gives the exact centrelines). ``sd_error_field``
returns that field itself, for experiments that need the SD error (experiments/hdmap_prior_bound.py).
"""

from __future__ import annotations

import numpy as np

from src.maps.hd_map import HDMap
from src.maps.sd_map import SDEdge, SDMap, SDNode

PERTURB_M = 10.0            # thesis 4.3.1: OSM centreline errors "on the order of 10 m"
CORRELATION_LENGTH_M = 50.0  # ours: OSM offsets drift over tens of metres, not metre by metre
N_FEATURES = 64             # ours: random Fourier features; enough for a smooth isotropic field

_MOTORWAY = {"highway", "interstate", "mainCarriageWay"}
_LINK = {"accessRamp", "exitRamp"}


class DisplacementField:
    """A smooth random 2-D vector field d(p) (metres) with correlation length ``length``."""

    def __init__(self, length: float, rng: np.random.Generator, n: int = N_FEATURES):
        if length <= 0:
            raise ValueError(f"correlation_length_m: {length}; expected a positive length in metres")
        self.w = rng.normal(0.0, 1.0 / length, size=(n, 2))      # spectral density of exp(-r^2 / 2 L^2)
        self.phase = rng.uniform(0.0, 2 * np.pi, size=(2, n))
        self.scale = np.sqrt(2.0 / n)
        self.gain = 1.0

    def __call__(self, p: np.ndarray) -> np.ndarray:
        arg = np.asarray(p, float) @ self.w.T                    # (..., n)
        dx = np.cos(arg + self.phase[0]).sum(-1)
        dy = np.cos(arg + self.phase[1]).sum(-1)
        return self.gain * self.scale * np.stack([dx, dy], axis=-1)


def _highway(subtypes: set[str]) -> str:
    if subtypes & _MOTORWAY:
        return "motorway"
    if subtypes & _LINK:
        return "motorway_link"
    return "unclassified"


def _clean(p: np.ndarray) -> np.ndarray:
    keep = np.concatenate([[True], np.linalg.norm(np.diff(p, axis=0), axis=1) > 1e-3])
    return p[keep]


def _centreline_graph(hd: HDMap) -> tuple[np.ndarray, list[tuple]]:
    """The exact SD geometry of ``hd``: node positions and (u, v, polyline, lanes_fwd, lanes_bwd,
    subtypes, road id) per edge, before any displacement."""
    nodes_xy: list[np.ndarray] = []
    x_node = {}
    for x in hd.intersections.values():
        x_node[x.id] = len(nodes_xy)
        nodes_xy.append(x.centroid)

    raw_edges = []   # (u, v, polyline, lanes_fwd, lanes_bwd, subtypes, road id)
    for road in hd.roads.values():
        pieces = []   # consecutive sections with equal lane counts
        for sid in road.section_ids:
            sec = hd.sections[sid]
            counts = [len(hd.segments[g].lane_ids) for g in sec.segment_ids]
            fwd, bwd = (counts[0], counts[1] if len(counts) > 1 else 0) if sec.forward else (0, counts[0])
            line = hd.section_centerline(sid)
            sub = {hd.lanes[k].subtype for g in sec.segment_ids for k in hd.segments[g].lane_ids}
            if pieces and pieces[-1][1] == (fwd, bwd):
                pieces[-1][0].append(line)
                pieces[-1][2].update(sub)
            else:
                pieces.append([[line], (fwd, bwd), set(sub)])
        start, end = road.ends
        prev_v = -1
        for i, (lines, (fwd, bwd), sub) in enumerate(pieces):
            poly = np.concatenate(lines)
            if i == 0:
                if start != -1:
                    u = x_node[start]
                    poly = np.concatenate([nodes_xy[u][None], poly])
                else:
                    u = len(nodes_xy)
                    nodes_xy.append(poly[0])
            else:
                u = prev_v
                poly = np.concatenate([nodes_xy[u][None], poly])
            if i == len(pieces) - 1:
                if end != -1:
                    v = x_node[end]
                    poly = np.concatenate([poly, nodes_xy[v][None]])
                else:
                    v = len(nodes_xy)
                    nodes_xy.append(poly[-1])
            else:
                v = len(nodes_xy)   # joint where the lane counts change
                nodes_xy.append(0.5 * (lines[-1][-1] + pieces[i + 1][0][0][0]))
                poly = np.concatenate([poly, nodes_xy[v][None]])
            prev_v = v
            poly = _clean(poly)
            if fwd == 0:   # one-way against the road: store it in its driving direction
                u, v, poly, fwd, bwd = v, u, poly[::-1], bwd, 0
            raw_edges.append((u, v, poly, fwd, bwd, sub, road.id))
    return np.array(nodes_xy), raw_edges


def _scaled_field(pts: np.ndarray, raw_edges: list[tuple], perturb_m: float, correlation_length_m: float,
                  seed: int) -> DisplacementField:
    if perturb_m < 0:
        raise ValueError(f"perturb_m: {perturb_m}; expected >= 0 metres")
    field = DisplacementField(correlation_length_m, np.random.default_rng(seed))
    if perturb_m > 0:
        probe = np.concatenate([pts] + [e[2] for e in raw_edges])
        peak = float(np.max(np.linalg.norm(field(probe), axis=1)))
        field.gain = perturb_m / peak if peak > 0 else 0.0
    else:
        field.gain = 0.0
    return field


def sd_error_field(hd: HDMap, perturb_m: float = PERTURB_M, correlation_length_m: float = CORRELATION_LENGTH_M,
                   seed: int = 0) -> DisplacementField:
    """The displacement field d(p) that ``derive_sd_map`` with the same arguments applies: the SD
    map's vertices are the exact centrelines' p + d(p) (for experiments that need the SD error itself)."""
    pts, raw_edges = _centreline_graph(hd)
    return _scaled_field(pts, raw_edges, perturb_m, correlation_length_m, seed)


def derive_sd_map(hd: HDMap, perturb_m: float = PERTURB_M, correlation_length_m: float = CORRELATION_LENGTH_M,
                  seed: int = 0) -> SDMap:
    """The SD map of ``hd``: one node per intersection, edges along road centrelines, perturbed."""
    pts, raw_edges = _centreline_graph(hd)
    field = _scaled_field(pts, raw_edges, perturb_m, correlation_length_m, seed)
    move = lambda p: p + field(p)

    deg = np.zeros(len(pts), int)
    for u, v, *_ in raw_edges:
        deg[u] += 1
        deg[v] += 1
    nodes = {}
    for i, xy in enumerate(pts):
        if deg[i] == 0:
            continue
        kind = "intersection" if deg[i] >= 3 else ("terminal" if deg[i] == 1 else "joint")
        nodes[i] = SDNode(id=i, xy=move(xy), kind=kind)
    edges = []
    for k, (u, v, poly, fwd, bwd, sub, rid) in enumerate(raw_edges):
        moved = move(poly)
        moved[0], moved[-1] = nodes[u].xy, nodes[v].xy
        edges.append(SDEdge(id=k, u=u, v=v, polyline=moved, name=f"road {rid}", highway=_highway(sub),
                            lanes_forward=fwd, lanes_backward=bwd, oneway=bwd == 0, osm_way_id=rid))
    return SDMap(nodes, edges, epsg=hd.epsg, origin=hd.origin.copy(), source=hd.source)
