"""Rendering of the HD map model (thesis 4.3.1): X(theta) per parameter type and the whole map.

- ``parameter_points(model, theta, idx)``: the points each parameter puts on the map, what the
  estimator (thesis 4.3.3) scores against the parameter type's distance transform (Table 4.1):
  a knot parameter (rb, lb, line) gives its one point base + theta * normal; a port parameter
  gives ``port_samples`` points along its port line (all four parameters of a port move that line).
- ``render(model, theta, frame, corner_round)``: road-region polygons (one per SD edge, from port
  to port or to the edge's terminal / joint end), intersection polygons (the port ends in
  counter-clockwise order, consecutive ports joined by a corner, below), lane lines (per edge and
  line index, between the ports) and road boundaries.

Intersection corners. The thesis's model joins consecutive ports by straight lines (its 4.4.3
names this as a limit: real kerbs are curved, so the chord adds road that is not there). Ours,
beyond the thesis: between consecutive ports, the left end P0 of one port and the right end P1 of
the next (looking out) are joined by a rational quadratic Bezier tangent to both road boundaries
(each boundary's direction read over ``CORNER_TANGENT_M`` from its port): control point V =
where the two boundaries, extended into the intersection, meet; weight w = k * sin(phi / 2),
phi = the angle at V; k = ``corner_round``, one model constant (``HDMapModel.corner_round``, not
in Theta: the prior fits it, src.runtime.maplite2.hdmap.prior, and the estimator never moves it), or, in
the per-corner mode (``HDMapModel.corner_params``, ours, beyond the thesis), each corner's own
``corner`` parameter of Theta, clipped to [0, ``CORNER_K_MAX``] (the prior fits its mean /
variance, the estimator moves it; ``corner_geometry`` / ``corner_control`` / ``corner_points``
give the estimator the same curve). With
equal tangent lengths |V - P0| = |V - P1| = t, k = 1 is the circular arc of radius t tan(phi / 2)
(a kerb radius); k -> 0 tends to the chord, k > 1 to the sharp corner V. k = 0 draws the thesis's
straight chords exactly (no extra vertex). A corner falls back to the chord where the tangents do
not meet in front of both ports (parallel, meeting behind a port, or meeting outside the polygon:
a reflex / concave corner), where the roads are nearly collinear (phi above ``CORNER_MAX_ANGLE``,
e.g. the straight kerb of a T-junction), where a tangent length exceeds ``CORNER_MAX_LEG`` chord
lengths, or at a node of fewer than 3 ports. Roads, borders and lane lines do not depend on k.

Roads and intersections share the port end points, so their union is gap-free at the ports.
A road whose two ports pass each other (s at the u port >= s at the v port) has no extent and is
not drawn. ``frame`` = (x, y, yaw) of a frame in the map frame (e.g. the vehicle pose): points
come out in that frame (src.geometry.se2.to_frame); None = the map frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from src.geometry import se2
from src.runtime.maplite2.hdmap.model import (
    CORNER,
    KNOT_TYPES,
    PORT_TYPES,
    HDMapModel,
    HDModelError,
    check_corner_round,
)

PORT_SAMPLES = 5   # ours: points per port line in X(theta) of a port parameter
CORNER_TANGENT_M = 2.0              # ours: the boundary's tangent at a port is read over this arc length
CORNER_MAX_ANGLE = np.radians(165)  # ours: corner angle phi above this = nearly collinear roads: chord
CORNER_MAX_LEG = 3.0                # ours: a tangent length above this many chord lengths: chord
CORNER_STEP_M = 0.5                 # ours: spacing of the corner curve's vertices (4..24 inner points)


@dataclass
class RenderedMap:
    roads: list[np.ndarray] = field(default_factory=list)           # closed rings
    road_edges: list[int] = field(default_factory=list)             # SD edge of each ring
    intersections: list[np.ndarray] = field(default_factory=list)   # closed rings
    intersection_nodes: list[int] = field(default_factory=list)
    lane_lines: list[np.ndarray] = field(default_factory=list)      # open polylines
    lane_line_ids: list[tuple[int, int]] = field(default_factory=list)   # (edge, line index)
    borders: list[np.ndarray] = field(default_factory=list)         # road boundaries (right, left per edge)

    def road_region(self) -> list[np.ndarray]:
        """Every ring of the drivable surface (roads and intersections)."""
        return self.roads + self.intersections


def _to(frame, pts: np.ndarray) -> np.ndarray:
    return pts if frame is None else se2.to_frame(np.asarray(frame, float), pts)


def _ring(p: np.ndarray) -> np.ndarray:
    return np.concatenate([p, p[:1]])


def parameter_points(model: HDMapModel, theta=None, idx=None, frame=None,
                     port_samples: int = PORT_SAMPLES) -> tuple[np.ndarray, np.ndarray]:
    """X(theta): (M, 2) points of the parameters ``idx`` (default all) and (M,) the position in ``idx``
    each point belongs to."""
    theta = model.check_theta(theta)
    idx = np.arange(model.n_params) if idx is None else np.asarray(idx, int)
    if idx.size and (idx.min() < 0 or idx.max() >= model.n_params):
        raise HDModelError(f"idx: values in [{idx.min()}, {idx.max()}]; expected 0..{model.n_params - 1}")
    knot = np.isin(model.ptype[idx], KNOT_TYPES)
    pts = [model.knot_points(theta, idx[knot])]
    owner = [np.flatnonzero(knot)]
    port_pos = np.flatnonzero(np.isin(model.ptype[idx], PORT_TYPES))
    if port_pos.size:
        g = model.port_geometry(theta)
        u = np.linspace(0.0, 1.0, port_samples)
        ports = model.p_port[idx[port_pos]]
        a, b = g["right"][ports], g["left"][ports]
        line = a[:, None, :] + u[None, :, None] * (b - a)[:, None, :]
        pts.append(line.reshape(-1, 2))
        owner.append(np.repeat(port_pos, port_samples))
    corner_pos = np.flatnonzero(model.ptype[idx] == CORNER)
    if corner_pos.size:   # the corner's curve vertices (its chord's middle where it is a chord)
        ks = model.corner_values(theta)
        for q in corner_pos:
            c = model.corners[model.p_corner[idx[q]]]
            geo = corner_geometry(model, theta, c)
            v = corner_curve(*geo, float(ks[c.index]))
            v = v if len(v) else 0.5 * (geo[0] + geo[2])[None]
            pts.append(v)
            owner.append(np.full(len(v), q))
    return _to(frame, np.concatenate(pts)), np.concatenate(owner)


def _edge_span(model: HDMapModel, eid: int, theta: np.ndarray) -> tuple[float, float]:
    ek = model.edges[eid]
    L = model.frames[eid].length
    s0 = theta[model.ports[ek.ports[0]].params[0]] if ek.ports[0] >= 0 else 0.0
    s1 = L - theta[model.ports[ek.ports[1]].params[0]] if ek.ports[1] >= 0 else L
    return float(s0), float(s1)


def _offset_line(model: HDMapModel, eid: int, offsets: np.ndarray, s_at: np.ndarray) -> np.ndarray:
    """Points at arc lengths ``s_at`` offset along the knot normals (linear in s between knots)."""
    ek = model.edges[eid]
    off = np.interp(s_at, ek.s, offsets)
    nx, ny = np.interp(s_at, ek.s, ek.normal[:, 0]), np.interp(s_at, ek.s, ek.normal[:, 1])
    n = np.stack([nx, ny], axis=1)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    return model.frames[eid].point(s_at) + off[:, None] * n


def _boundary_out(model: HDMapModel, theta: np.ndarray, port: int, side: str) -> np.ndarray:
    """Unit outward direction (away from the node) of the road boundary on ``side`` ('right' /
    'left', looking out) of ``port``, read over ``CORNER_TANGENT_M`` from the port along the edge."""
    p = model.ports[port]
    ek, L = model.edges[p.edge], model.frames[p.edge].length
    # u end: right (looking out) = the edge's right boundary, out = +s; v end: right = the edge's left, out = -s
    arr = (ek.rb if side == "right" else ek.lb) if p.end == 0 else (ek.lb if side == "right" else ek.rb)
    out = 1.0 if p.end == 0 else -1.0
    s0 = float(np.clip(theta[p.params[0]] if p.end == 0 else L - theta[p.params[0]], 0.0, L))
    h = max(min(CORNER_TANGENT_M, 0.5 * L), 1e-3)
    s1 = float(np.clip(s0 + out * h, 0.0, L))
    if abs(s1 - s0) < 1e-6:   # port at the edge's far end: read the tangent on the node's side
        s0, s1 = float(np.clip(s0 - out * h, 0.0, L)), s0
    a, b = _offset_line(model, p.edge, theta[arr], np.array([s0, s1]))
    v = (b - a) * np.sign(s1 - s0) * out
    n = float(np.linalg.norm(v))
    return v / n if n > 1e-9 else model.frames[p.edge].tangent(s0) * out


def corner_geometry(model: HDMapModel, theta: np.ndarray, corner, ports: dict | None = None) -> tuple:
    """(p0, u0, p1, u1) of an ``model.Corner`` at ``theta``: the left end of its first port,
    that boundary's outward direction, the right end of the next port and its direction
    (``ports``: ``model.port_geometry(theta)`` when already computed)."""
    g = model.port_geometry(theta) if ports is None else ports
    return (g["left"][corner.left_of], _boundary_out(model, theta, corner.left_of, "left"),
            g["right"][corner.right_of], _boundary_out(model, theta, corner.right_of, "right"))


def corner_control(p0, u0, p1, u1):
    """(V, sin(phi / 2), inner vertex count) of the corner from ``p0`` (boundary out along ``u0``) to
    ``p1`` (out along ``u1``), or None where it falls back to the chord whatever its k (module doc)."""
    p0, u0, p1, u1 = (np.asarray(v, float) for v in (p0, u0, p1, u1))
    chord = p1 - p0
    c = float(np.linalg.norm(chord))
    if c < 1e-6:
        return None
    # V = p0 - a u0 = p1 - b u1 (both boundaries extended back into the intersection)
    m = np.stack([-u0, u1], axis=1)
    det = float(np.linalg.det(m))
    if abs(det) < 1e-9:
        return None
    a, b = np.linalg.solve(m, chord)
    if a <= 1e-6 or b <= 1e-6 or max(a, b) > CORNER_MAX_LEG * c:
        return None
    v = p0 - a * u0
    if chord[0] * (v - p0)[1] - chord[1] * (v - p0)[0] <= 0:   # V outside the ring (reflex corner)
        return None
    phi = float(np.arccos(np.clip(u0 @ u1, -1.0, 1.0)))   # angle at V between V->p0 (= u0) and V->p1 (= u1)
    if phi > CORNER_MAX_ANGLE:
        return None
    return v, float(np.sin(0.5 * phi)), int(np.clip(np.ceil((a + b) / CORNER_STEP_M), 4, 24))


def corner_points(p0, v, p1, w, t) -> np.ndarray:
    """Points of the rational quadratic Bezier (p0, V, p1), weight ``w`` at parameters ``t`` (N, 1)."""
    b0, b1, b2 = (1 - t) ** 2, 2 * w * t * (1 - t), t ** 2
    return (b0 * p0 + b1 * v + b2 * p1) / (b0 + b1 + b2)


def corner_curve(p0, u0, p1, u1, k: float) -> np.ndarray:
    """Inner vertices (N, 2) of the corner from ``p0`` (its road boundary runs out along ``u0``) to
    ``p1`` (out along ``u1``), shape ``k`` (module doc); (0, 2) = the straight chord."""
    if k <= 0:
        return np.zeros((0, 2))
    ctl = corner_control(p0, u0, p1, u1)
    if ctl is None:
        return np.zeros((0, 2))
    v, sin_half, n = ctl
    t = np.linspace(0.0, 1.0, n + 2)[1:-1, None]
    return corner_points(np.asarray(p0, float), v, np.asarray(p1, float), k * sin_half, t)


def render(model: HDMapModel, theta=None, frame=None, corner_round: float | None = None) -> RenderedMap:
    """Roads, intersections and lane lines of the model at ``theta`` (default its mean), in ``frame``.
    ``corner_round``: one shape k for every intersection corner (module doc); default the model's
    (its per-corner parameters in the per-corner mode, else its ``corner_round``)."""
    theta = model.check_theta(theta)
    kc = model.corner_round if corner_round is None else check_corner_round(corner_round)
    per_corner = None   # (left port) -> k, per-corner mode
    if corner_round is None and model.corner_params:
        ks = model.corner_values(theta)
        per_corner = {c.left_of: float(ks[c.index]) for c in model.corners}
        kc = 1.0 if per_corner else 0.0   # any > 0: the curve branch below, each corner with its own k
    out = RenderedMap()
    ports = model.port_geometry(theta)
    tol = 1e-6
    for eid, ek in model.edges.items():
        s0, s1 = _edge_span(model, eid, theta)
        if s1 - s0 <= tol:
            continue
        has_u, has_v = ek.ports[0] >= 0, ek.ports[1] >= 0
        inner = (ek.s > s0 + tol if has_u else ek.s >= s0) & (ek.s < s1 - tol if has_v else ek.s <= s1)
        k = np.flatnonzero(inner)
        rb = ek.base[k] + theta[ek.rb[k], None] * ek.normal[k]
        lb = ek.base[k] + theta[ek.lb[k], None] * ek.normal[k]
        # at a u port, the edge's right is the port's right; at a v port it is the port's left
        if has_u:
            rb = np.concatenate([ports["right"][ek.ports[0]][None], rb])
            lb = np.concatenate([ports["left"][ek.ports[0]][None], lb])
        if has_v:
            rb = np.concatenate([rb, ports["left"][ek.ports[1]][None]])
            lb = np.concatenate([lb, ports["right"][ek.ports[1]][None]])
        if len(rb) < 2:
            continue
        out.roads.append(_to(frame, _ring(np.concatenate([rb, lb[::-1]]))))
        out.road_edges.append(eid)
        out.borders += [_to(frame, rb), _to(frame, lb)]
        s_line = np.concatenate([[s0] if has_u else [], ek.s[k], [s1] if has_v else []])
        for j in range(ek.n_lines):
            line = _offset_line(model, eid, theta[ek.lines[:, j]], s_line)
            out.lane_lines.append(_to(frame, line))
            out.lane_line_ids.append((eid, j))
    for node, order in model.intersections.items():
        k_of = (lambda i: kc) if per_corner is None else per_corner.__getitem__
        out.intersections.append(_to(frame, _node_ring(model, theta, ports, order, kc > 0, k_of)))
        out.intersection_nodes.append(node)
    return out


def _node_ring(model: HDMapModel, theta: np.ndarray, ports: dict, order: list[int], curved: bool, k_of) -> np.ndarray:
    """Closed intersection ring of the ports ``order``; ``k_of(i)``: the shape of the corner that
    starts at the left end of port i (used when ``curved``)."""
    if not curved or len(order) < 3:
        pts = np.concatenate([[ports["right"][i], ports["left"][i]] for i in order])
    else:
        parts = []
        for i, j in zip(order, order[1:] + order[:1]):
            parts += [ports["right"][i][None], ports["left"][i][None]]
            parts.append(corner_curve(ports["left"][i], _boundary_out(model, theta, i, "left"),
                                      ports["right"][j], _boundary_out(model, theta, j, "right"), k_of(i)))
        pts = np.concatenate(parts)
    return _ring(pts)


def intersection_ring(model: HDMapModel, theta: np.ndarray, node: int, k_by_left_port: dict[int, float]) -> np.ndarray:
    """The closed ring of intersection ``node`` at ``theta`` with the corner shapes ``k_by_left_port``
    (port index -> k of the corner starting at its left end), in the map frame (the per-corner fit)."""
    theta = model.check_theta(theta)
    order = model.intersections[node]
    return _node_ring(model, theta, model.port_geometry(theta), order, True, lambda i: float(k_by_left_port[i]))
