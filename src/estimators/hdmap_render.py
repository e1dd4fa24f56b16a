"""Rendering of the HD map model (thesis 4.3.1): X(theta) per parameter type and the whole map.

- ``parameter_points(model, theta, idx)``: the points each parameter puts on the map, what the
  estimator (thesis 4.3.3) scores against the parameter type's distance transform (Table 4.1):
  a knot parameter (rb, lb, line) gives its one point base + theta * normal; a port parameter
  gives ``port_samples`` points along its port line (all four parameters of a port move that line).
- ``render(model, theta, frame)``: road-region polygons (one per SD edge, from port to port or to
  the edge's terminal / joint end), intersection polygons (the port ends in counter-clockwise
  order, consecutive ports joined by straight lines, as the thesis's model does), lane lines
  (per edge and line index, between the ports) and road boundaries.

Roads and intersections share the port end points, so their union is gap-free at the ports.
A road whose two ports pass each other (s at the u port >= s at the v port) has no extent and is
not drawn. ``frame`` = (x, y, yaw) of a frame in the map frame (e.g. the vehicle pose): points
come out in that frame (src.estimators.se2.to_frame); None = the map frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from src.estimators import se2
from src.estimators.hdmap_model import KNOT_TYPES, PORT_TYPES, HDMapModel, HDModelError

PORT_SAMPLES = 5   # ours: points per port line in X(theta) of a port parameter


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


def render(model: HDMapModel, theta=None, frame=None) -> RenderedMap:
    """Roads, intersections and lane lines of the model at ``theta`` (default its mean), in ``frame``."""
    theta = model.check_theta(theta)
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
        pts = np.concatenate([[ports["right"][i], ports["left"][i]] for i in order])
        out.intersections.append(_to(frame, _ring(pts)))
        out.intersection_nodes.append(node)
    return out
