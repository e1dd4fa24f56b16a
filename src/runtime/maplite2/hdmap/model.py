"""The SD-relative HD map model M_HD = {M_SD, Theta} of thesis 4.3.1 ("HD Map Model", Fig. 4-3).

Structure (built from the SD map alone, fixed for the life of a model):
- road layer: chains of SD edges between intersections (degree D >= 3) and terminals (D = 1),
  running through joints (D = 2); ``roads`` lists them as (edge, along) tuples;
- section layer: one SD edge = one section (derive_sd_map / OSM split ways where lane counts
  change); joints are the transitions between sections;
- segment layer: each driving direction of a section, (edge, +1) along u -> v, (edge, -1) back.

Parameters Theta (one flat vector, ``mean`` / ``var`` alongside; Table 4.1 types in ``TYPES``):
- knots every <= ``knot_dist`` metres along each SD edge, from its u end to its v end (both ends
  included, equal spacing; ours: the whole edge, not only between the ports, so that a port may
  move without changing the knot set; knots beyond a port are simply not rendered). Per knot:
  ``rb`` / ``lb`` = signed offset (metres) of the right / left road boundary along the knot's
  left normal n (u -> v frame: right boundary ~ negative), and ``line`` j = 0..L-1 = offsets of
  the L = lanes_forward + lanes_backward - 1 lane lines inside the road, right to left (for a
  two-way road line ``lanes_forward - 1`` is the centre divider). The knot normal is the
  direction of the SD polyline over +-1 m around the knot, rotated left; at joints the two
  edges' end tangents are averaged so that consecutive sections meet without a wedge.
- ports: one per (intersection node, incident edge end). ``port_d`` = arc length from the node
  along the SD edge to the port centre P; ``port_a`` = angle (rad, counter-clockwise) of the port
  line against the outward left normal at P (outward = pointing from the node into the road);
  ``port_r`` / ``port_l`` = distances from P along the port line to its right / left end, as
  seen looking out of the intersection. At a port at the u end "right" is the edge's right side,
  at the v end it is the edge's left side.

Everything is measured relative to the SD polylines with rigid-invariant operations, so moving
the SD basemap by any SE(2) transform moves the rendered geometry and leaves Theta unchanged
(tests/hdmap). ``anchors`` / ``in_view`` / ``knot_points`` give the estimator (thesis 4.3.3) the
vectorised access it needs: index groups per type, the rendering X(theta) of knot parameters as
base + theta * normal, and the port lines (src.runtime.maplite2.hdmap.render).

Intersection corners (ours, beyond the thesis, which joins ports by straight lines; 4.4.3 names
that as a limit): each corner between consecutive ports is drawn with a shape k >= 0
(src.runtime.maplite2.hdmap.render: 0 = the thesis's straight chords; 1 = circular arcs tangent to both
road boundaries). Two modes:
- global (the default, ``corner_params=False``): ``corner_round`` is one model constant, not in
  Theta, shared by every corner (the MapLite prior fits it, src.runtime.maplite2.hdmap.prior; the
  estimator never moves it);
- per corner (``corner_params=True``, ours, beyond the thesis): Theta gets one
  parameter of type ``corner`` per pair of consecutive ports (counter-clockwise) of each
  intersection of >= 3 ports, appended after every other parameter (so the other types keep their
  indices), bounded to [0, ``CORNER_K_MAX``] when rendered. ``corners`` lists them; their feature
  is the SD angle between the two ports' bearings (rad; ~ the corner's angle phi). The prior
  regresses their mean / variance and the estimator moves them; ``corner_round`` is then unused.

Nominal lateral coordinates (features for the prior, src.runtime.maplite2.hdmap.prior): a two-way road's
SD line is its centre divider (derive_sd_map, OSM), so the right boundary lies ``lanes_forward``
lanes to the right and line j at j + 1 - lanes_forward lanes; a one-way road's SD line is its
middle, so both boundaries lie n / 2 lanes out and line j at j + 1 - n / 2.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from src.geometry import se2
from src.geometry.polyline import PolylineFrame, rot90, unit
from src.maps.sd_map import SDMap
from src.utils.errors import MapliteError

KNOT_DIST_M = 5.0          # ours: thesis 4.3.1 names knot_dist without a value
TANGENT_HALF_M = 1.0       # ours: half window of the knot tangent (smooths OSM vertices)
PORT_DIRECTION_M = 10.0    # ours: arc length at which a port's angular order around its node is read

CORNER_K_MAX = 2.0         # ours: per-corner shapes are bounded to [0, this] (2 = close to the sharp corner)

TYPES = ("rb", "lb", "line", "port_d", "port_a", "port_r", "port_l", "corner")
RB, LB, LINE, PORT_D, PORT_A, PORT_R, PORT_L, CORNER = range(len(TYPES))
KNOT_TYPES = (RB, LB, LINE)
PORT_TYPES = (PORT_D, PORT_A, PORT_R, PORT_L)
# Table 4.1: the distance transform each parameter type is scored against (corner: ours, the
# road-region edge, src.runtime.maplite2.hdmap.estimator)
TYPE_CLASS = {"rb": "road", "lb": "road", "line": "lane_line", "port_d": "intersection",
              "port_a": "intersection", "port_r": "intersection", "port_l": "intersection", "corner": "road"}
TYPE_UNIT = {"rb": "m", "lb": "m", "line": "m", "port_d": "m", "port_a": "rad", "port_r": "m", "port_l": "m",
             "corner": "1"}


class HDModelError(MapliteError, ValueError):
    """Bad input to the HD map model: names the edge / node / field and the expected form."""


@dataclass
class EdgeKnots:
    """Knot layout of one SD edge (section). Index arrays point into the flat parameter vector."""

    edge: int
    lanes: tuple[int, int]          # (lanes_forward, lanes_backward) used by the model
    s: np.ndarray                   # (K,) arc length of each knot
    base: np.ndarray                # (K, 2) knot points on the SD polyline
    normal: np.ndarray              # (K, 2) unit left normals (u -> v frame)
    rb: np.ndarray                  # (K,) int
    lb: np.ndarray                  # (K,) int
    lines: np.ndarray               # (K, L) int
    line_coord: np.ndarray          # (L,) nominal lateral coordinate of each line, in lanes
    lanes_right: float              # nominal lanes between the SD line and the right boundary
    lanes_left: float
    ports: tuple[int, int]          # port index at the u / v end, -1 where the end is no intersection

    @property
    def n_lines(self) -> int:
        return self.lines.shape[1]


@dataclass(frozen=True)
class Port:
    """An intersection entry/exit port: where SD edge ``edge`` (its ``end``: 0 = u, 1 = v) leaves ``node``."""

    index: int
    node: int
    edge: int
    end: int
    params: tuple[int, int, int, int]   # flat indices of port_d, port_a, port_r, port_l
    lanes_right: float                  # nominal lanes to the right / left of the SD line, looking out
    lanes_left: float
    cross_lanes: int                    # most lanes (both directions) of the node's other edges
    degree: int


@dataclass(frozen=True)
class Corner:
    """The intersection corner from the left end of port ``left_of`` to the right end of the next
    port ``right_of`` (counter-clockwise, looking out), shape parameter ``param`` (per-corner mode)."""

    index: int
    node: int
    left_of: int
    right_of: int
    param: int
    angle: float                        # SD angle between the two ports' bearings (rad), the prior's feature


def nominal_layout(lanes_forward: int, lanes_backward: int) -> tuple[float, float, np.ndarray]:
    """(lanes right of the SD line, lanes left of it, (L,) lateral coordinate of each lane line), in lanes."""
    f, b = int(lanes_forward), int(lanes_backward)
    n = f + b
    if b == 0:
        return n / 2.0, n / 2.0, np.arange(1, n, dtype=float) - n / 2.0
    return float(f), float(b), np.arange(1, n, dtype=float) - f


def check_corner_round(k) -> float:
    """The corner shape k as a float >= 0, or an error naming the field and its expected form."""
    try:
        v = float(k)
    except (TypeError, ValueError):
        v = float("nan")
    if not np.isfinite(v) or v < 0:
        raise HDModelError(f"corner_round: {k!r}; expected a finite number >= 0 "
                           "(0 = straight chords, 1 = circular arcs)")
    return v


def lane_count_known(lanes_forward, lanes_backward) -> bool:
    return (lanes_forward is not None and lanes_backward is not None and lanes_forward >= 1
            and lanes_backward >= 0)


class HDMapModel:
    """M_HD = {M_SD, Theta}: structure from ``sd``, flat parameter arrays ``mean`` / ``var``.

    ``lane_counts`` (edge id -> (forward, backward)) overrides the SD edges' counts; an edge whose
    count is unknown (None or no forward lane) and has no override is an error here (the prior's
    ``model_for`` fills it with its default and says so). ``corner_round``: the intersection
    corners' shape (module doc; 0 = straight chords) in the global mode; ``corner_params``: one
    ``corner`` parameter per intersection corner in Theta instead (module doc).
    """

    def __init__(self, sd: SDMap, knot_dist: float = KNOT_DIST_M,
                 lane_counts: dict[int, tuple[int, int]] | None = None, corner_round: float = 0.0,
                 corner_params: bool = False):
        if not np.isfinite(knot_dist) or knot_dist <= 0:
            raise HDModelError(f"knot_dist: {knot_dist}; expected a positive distance in metres")
        self.sd = sd
        self.corner_round = check_corner_round(corner_round)
        self.corner_params = bool(corner_params)
        self.knot_dist = float(knot_dist)
        self.degree = sd.degree()
        lane_counts = dict(lane_counts or {})
        self.frames = {e.id: PolylineFrame(e.polyline, TANGENT_HALF_M) for e in sd.edges}

        counts = {}
        for e in sd.edges:
            fb = lane_counts.get(e.id, (e.lanes_forward, e.lanes_backward))
            if not lane_count_known(*fb):
                raise HDModelError(f"{sd.source or 'SDMap'}: edge {e.id} lanes_forward/lanes_backward = {fb}; "
                                   "expected lanes_forward >= 1 and lanes_backward >= 0 (or a lane_counts entry)")
            counts[e.id] = (int(fb[0]), int(fb[1]))
        self.lane_counts = counts

        ptype, p_edge, p_knot, p_line, p_port, feature = [], [], [], [], [], []

        def add(t, edge=-1, knot=-1, line=-1, port=-1, feat=0.0) -> int:
            ptype.append(t)
            p_edge.append(edge)
            p_knot.append(knot)
            p_line.append(line)
            p_port.append(port)
            feature.append(feat)
            return len(ptype) - 1

        # ports first (their indices go into the edges' layout)
        self.ports: list[Port] = []
        port_at: dict[tuple[int, int], int] = {}
        for e in sd.edges:
            for end, node in ((0, e.u), (1, e.v)):
                D = self.degree[node]
                if D < 3:
                    continue
                others = [sum(counts[o.id]) for o in sd.edges if o.id != e.id and node in (o.u, o.v)]
                right, left, _ = nominal_layout(*counts[e.id])
                if end == 1:
                    right, left = left, right
                k = len(self.ports)
                cross = max(others) if others else sum(counts[e.id])
                idx = (add(PORT_D, e.id, port=k, feat=cross), add(PORT_A, e.id, port=k),
                       add(PORT_R, e.id, port=k, feat=right), add(PORT_L, e.id, port=k, feat=left))
                self.ports.append(Port(k, node, e.id, end, idx, right, left, cross, D))
                port_at[(e.id, end)] = k

        self.edges: dict[int, EdgeKnots] = {}
        for e in sd.edges:
            fr = self.frames[e.id]
            n = max(int(np.ceil(fr.length / self.knot_dist - 1e-9)), 1)
            s = np.linspace(0.0, fr.length, n + 1)
            normal = fr.normal(s)
            for k_end, node in ((0, e.u), (-1, e.v)):
                if self.degree[node] == 2:
                    normal[k_end] = self._joint_normal(e.id, node, k_end)
            f, b = counts[e.id]
            right, left, coord = nominal_layout(f, b)
            rb = np.array([add(RB, e.id, k, feat=right) for k in range(len(s))])
            lb = np.array([add(LB, e.id, k, feat=left) for k in range(len(s))])
            lines = np.array([[add(LINE, e.id, k, j, feat=coord[j]) for j in range(len(coord))]
                              for k in range(len(s))], dtype=int).reshape(len(s), len(coord))
            self.edges[e.id] = EdgeKnots(e.id, (f, b), s, fr.point(s), normal, rb, lb, lines, coord, right, left,
                                         (port_at.get((e.id, 0), -1), port_at.get((e.id, 1), -1)))

        # intersections: ports in counter-clockwise order of their outward direction
        self.intersections: dict[int, list[int]] = {}
        for p in self.ports:
            self.intersections.setdefault(p.node, []).append(p.index)
        for node, idx in self.intersections.items():
            # counter-clockwise from the node's first port: the same order in any frame
            ang = [(self.port_bearing(self.ports[i]) - self.port_bearing(self.ports[idx[0]])) % (2 * np.pi)
                   for i in idx]
            self.intersections[node] = [i for _, i in sorted(zip(ang, idx))]

        # per-corner shapes (module doc): appended after every other parameter
        self.corners: list[Corner] = []
        if self.corner_params:
            for node, order in self.intersections.items():
                if len(order) < 3:
                    continue
                for i, j in zip(order, order[1:] + order[:1]):
                    gap = float((self.port_bearing(self.ports[j]) - self.port_bearing(self.ports[i])) % (2 * np.pi))
                    k = add(CORNER, feat=gap)
                    self.corners.append(Corner(len(self.corners), node, i, j, k, gap))

        self.ptype = np.array(ptype, dtype=np.int8)
        self.p_edge = np.array(p_edge, dtype=int)
        self.p_knot = np.array(p_knot, dtype=int)
        self.p_line = np.array(p_line, dtype=int)
        self.p_port = np.array(p_port, dtype=int)
        self.feature = np.array(feature, dtype=float)
        self.p_degree = np.zeros(len(ptype), dtype=int)
        for p in self.ports:
            self.p_degree[list(p.params)] = p.degree
        self.p_corner = np.full(len(ptype), -1, dtype=int)
        for c in self.corners:
            self.p_corner[c.param] = c.index
            self.p_degree[c.param] = self.degree[c.node]
        self.groups = {name: np.flatnonzero(self.ptype == t) for t, name in enumerate(TYPES)}
        self.mean = np.zeros(len(ptype))
        self.var = np.ones(len(ptype))

        # knot parameters render as base + theta * normal (thesis "perpendicular distance")
        self.base = np.full((len(ptype), 2), np.nan)
        self.normal = np.full((len(ptype), 2), np.nan)
        for ek in self.edges.values():
            for arr in (ek.rb, ek.lb):
                self.base[arr], self.normal[arr] = ek.base, ek.normal
            if ek.n_lines:
                self.base[ek.lines] = ek.base[:, None, :]
                self.normal[ek.lines] = ek.normal[:, None, :]

        self.roads = self._road_chains()

    # ---- structure helpers -----------------------------------------------------------------
    def _joint_normal(self, edge_id: int, node: int, k_end: int) -> np.ndarray:
        """Left normal at a joint: the mean of this edge's and the other edge's end tangents."""
        fr = self.frames[edge_id]
        t = fr.tangent(0.0 if k_end == 0 else fr.length)
        for o in self.sd.edges:
            if o.id == edge_id or node not in (o.u, o.v):
                continue
            fo = self.frames[o.id]
            to = fo.tangent(0.0 if o.u == node else fo.length)
            # orient the other tangent along this edge's direction through the joint
            along = (o.u == node) == (k_end == -1)
            t = unit(t + (to if along else -to))
            break
        return rot90(t)

    def port_bearing(self, port: Port) -> float:
        """Outward SD bearing (rad) of ``port``: from its node to the point PORT_DIRECTION_M along its edge."""
        fr = self.frames[port.edge]
        s = min(PORT_DIRECTION_M, 0.5 * fr.length)
        q = fr.point(s if port.end == 0 else fr.length - s)
        d = q - self.sd.nodes[port.node].xy
        return float(np.arctan2(d[1], d[0]))

    def _road_chains(self) -> list[list[tuple[int, bool]]]:
        """Road layer: maximal chains of edges through joints, as (edge id, traversed u -> v)."""
        seen, roads = set(), []
        by_node: dict[int, list[int]] = {}
        for e in self.sd.edges:
            by_node.setdefault(e.u, []).append(e.id)
            by_node.setdefault(e.v, []).append(e.id)

        def walk(eid: int, from_node: int) -> list[tuple[int, bool]]:
            chain = []
            while True:
                e = self.sd.edges[eid]
                along = e.u == from_node
                chain.append((eid, along))
                seen.add(eid)
                nxt_node = e.v if along else e.u
                if self.degree[nxt_node] != 2:
                    return chain
                nxt = [o for o in by_node[nxt_node] if o != eid and o not in seen]
                if not nxt:
                    return chain
                eid, from_node = nxt[0], nxt_node

        for e in self.sd.edges:
            if e.id in seen:
                continue
            if self.degree[e.u] != 2:
                roads.append(walk(e.id, e.u))
            elif self.degree[e.v] != 2:
                roads.append(walk(e.id, e.v))
        for e in self.sd.edges:   # rings made only of joints
            if e.id not in seen:
                roads.append(walk(e.id, e.u))
        return roads

    @property
    def segments(self) -> list[tuple[int, int]]:
        """Segment layer: (edge id, +1 for u -> v / -1 for v -> u) per driving direction."""
        out = []
        for eid, (f, b) in self.lane_counts.items():
            out += [(eid, 1)] if f else []
            out += [(eid, -1)] if b else []
        return out

    # ---- access ----------------------------------------------------------------------------
    @property
    def n_params(self) -> int:
        return len(self.ptype)

    def edge_knots(self, edge_id: int) -> EdgeKnots:
        if edge_id not in self.edges:
            raise HDModelError(f"SD edge {edge_id} is not in the HD map model "
                               f"(edges {sorted(self.edges)[:5]}...{len(self.edges)} in all)")
        return self.edges[edge_id]

    def node_ports(self, node_id: int) -> list[Port]:
        if node_id not in self.intersections:
            raise HDModelError(f"SD node {node_id} is not an intersection of the HD map model "
                               f"(degree {self.degree.get(node_id, 'missing')}; expected >= 3)")
        return [self.ports[i] for i in self.intersections[node_id]]

    def check_theta(self, theta, field: str = "theta") -> np.ndarray:
        t = np.asarray(self.mean if theta is None else theta, float)
        if t.shape != (self.n_params,) or not np.all(np.isfinite(t)):
            raise HDModelError(f"{field}: shape {t.shape}; expected finite ({self.n_params},) "
                               "(one value per model parameter)")
        return t

    def type_of(self, idx) -> np.ndarray:
        return np.array(TYPES)[self.ptype[np.asarray(idx, int)]]

    def class_of(self, idx) -> np.ndarray:
        """Table 4.1 distance-transform class ('road' | 'intersection' | 'lane_line') per parameter."""
        return np.array([TYPE_CLASS[t] for t in self.type_of(idx)])

    # ---- geometry --------------------------------------------------------------------------
    def port_geometry(self, theta=None) -> dict[str, np.ndarray]:
        """Per port (n_ports,): centre P, unit line direction (towards its left end), right / left ends."""
        theta = self.check_theta(theta)
        if not self.ports:
            z = np.zeros((0, 2))
            return {"centre": z, "direction": z, "right": z, "left": z}
        idx = np.array([p.params for p in self.ports])
        d, a, r, l = (theta[idx[:, i]] for i in range(4))
        centre, direction = np.zeros((len(idx), 2)), np.zeros((len(idx), 2))
        for i, p in enumerate(self.ports):
            fr = self.frames[p.edge]
            s = d[i] if p.end == 0 else fr.length - d[i]
            t_out = fr.tangent(s) * (1.0 if p.end == 0 else -1.0)
            centre[i] = fr.point(s)
            n_left = rot90(t_out)
            c, sn = np.cos(a[i]), np.sin(a[i])
            direction[i] = c * n_left + sn * rot90(n_left)
        return {"centre": centre, "direction": direction,
                "right": centre - r[:, None] * direction, "left": centre + l[:, None] * direction}

    def knot_points(self, theta=None, idx=None) -> np.ndarray:
        """X(theta) of knot parameters (rb, lb, line): (len(idx), 2) points base + theta * normal."""
        theta = self.check_theta(theta)
        idx = self.groups_union(KNOT_TYPES) if idx is None else np.asarray(idx, int)
        if np.any(~np.isin(self.ptype[idx], KNOT_TYPES)):
            raise HDModelError("knot_points: idx holds port parameters; expected rb / lb / line indices")
        return self.base[idx] + theta[idx, None] * self.normal[idx]

    def groups_union(self, types) -> np.ndarray:
        return np.flatnonzero(np.isin(self.ptype, list(types)))

    def anchors(self, theta=None) -> np.ndarray:
        """(P, 2) map-frame point each parameter is tied to: knot point, its port's centre, or (a
        corner) the middle of the chord between its two port ends."""
        theta = self.check_theta(theta)
        out = self.base.copy()
        if self.ports:
            g = self.port_geometry(theta)
            ports = self.p_port >= 0
            out[ports] = g["centre"][self.p_port[ports]]
            for c in self.corners:
                out[c.param] = 0.5 * (g["left"][c.left_of] + g["right"][c.right_of])
        return out

    def corner_values(self, theta=None) -> np.ndarray:
        """(n_corners,) the corners' shapes k at ``theta``, clipped to [0, CORNER_K_MAX] (per-corner mode)."""
        theta = self.check_theta(theta)
        idx = np.array([c.param for c in self.corners], dtype=int)
        return np.clip(theta[idx], 0.0, CORNER_K_MAX)

    def in_view(self, pose, half_extent, theta=None, margin: float = 0.0) -> np.ndarray:
        """(P,) bool: parameters whose anchor lies in the rectangle |x| <= hx - margin, |y| <= hy - margin
        of the frame ``pose`` = (x, y, yaw) in the map frame (e.g. the vehicle's BEV grid)."""
        hx, hy = (float(half_extent), float(half_extent)) if np.ndim(half_extent) == 0 else map(float, half_extent)
        v = se2.to_frame(np.asarray(pose, float), self.anchors(theta))
        return (np.abs(v[:, 0]) <= hx - margin) & (np.abs(v[:, 1]) <= hy - margin)

    def copy_values(self, mean, var=None, corner_round: float | None = None) -> HDMapModel:
        """A shallow copy sharing the structure, with its own mean / var arrays (and corner shape)."""
        out = object.__new__(HDMapModel)
        out.__dict__.update(self.__dict__)
        out.mean = self.check_theta(mean, "mean").copy()
        out.var = self.var.copy() if var is None else self.check_theta(var, "var").copy()
        if corner_round is not None:
            out.corner_round = check_corner_round(corner_round)
        return out

    def transformed_basemap(self, x: float, y: float, yaw: float) -> HDMapModel:
        """The same Theta on the SD map moved by (x, y, yaw): the rendered geometry moves with it."""
        out = HDMapModel(self.sd.transformed(x, y, yaw), self.knot_dist, self.lane_counts, self.corner_round,
                         self.corner_params)
        return out.copy_values(self.mean, self.var)
