"""The road graph of route planning on the registered SD map (thesis 3.3.4).

The map becomes a directed graph (both directions unless one-way) with Euclidean edge weights
(polyline lengths); A* with the straight-line heuristic finds the shortest route. A route starts
and ends part-way along edges: the vehicle pose and the goal are projected onto the nearest edge,
and only the direction that agrees with the vehicle heading is allowed at the start.

Turns (ours; the thesis plans on nodes): the search runs over directed edges, a state being
(node, edge it was reached by, direction), so a turn rule holds at every node of the route. No
U-turn back along the edge the car came by, and at a junction no turn sharper than
``max_turn_deg`` (135 deg, the heading change between the arriving and the leaving edge over
their first ``turn_span`` = 10 m). Why: a car with a 4.4 m turning radius cannot make a 160 deg
turn on 5-7 m roads; on the benchmark's map 6 of 531 junction turns are sharper than 135 deg (the
apex of a small triangle of junctions, acute Y forks), and a node-only A* routed through one of
them into a road departure. The goal end obeys the same rule: the turn from the last arriving
edge into the goal's edge. A car stopped just before a junction (at a goal there) therefore never
gets a route that drives 3 m on and U-turns back the way it came.

``plan`` may be given the start edge and its direction (``start_edge``): the replanner
(src.runtime.maplite.planning.replanner) passes the route's own edge under a vehicle still on its
route, so that a full replan near an intersection does not snap the car onto a side road.

Faults: a goal farther than ``goal_tolerance`` from every edge (off the graph), or a goal in
another component / behind one-way streets (unreachable), gives ``RouteError``; so do a start
farther than ``start_tolerance`` from every edge (the vehicle pose is not on this map: a lost
localization, not a route problem) and a non-finite start, heading or goal (ours: a NaN heading
used to pick the start edge's direction at random). ``RouteError.kind`` says which.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass, field

import numpy as np

from src.geometry.polyline import arc_length, point_at, project_on_segments
from src.maps.sd_map import SDMap, resample_polyline
from src.utils.config import ConfigError
from src.utils.errors import MapliteError


START_TOLERANCE_M = 50.0   # ours: default of ``plan``'s start_tolerance (the stack's lives in StackParams)

ROUTE_ERROR_KINDS = ("goal_off_graph", "start_off_graph", "unreachable", "invalid_input")


class RouteError(MapliteError, RuntimeError):
    """No route: the goal is off the road graph or unreachable from the start, the start is off the
    graph, or an input is not finite. ``kind`` is one of ``ROUTE_ERROR_KINDS``."""

    def __init__(self, message: str, kind: str = "unreachable"):
        super().__init__(message)
        self.kind = kind if kind in ROUTE_ERROR_KINDS else "unreachable"


@dataclass
class EdgeProjection:
    edge_id: int
    s: float            # arc length along the edge polyline from its u end
    distance: float     # lateral distance from the query point
    tangent: np.ndarray


@dataclass
class Route:
    """A route in the map frame: a polyline, the graph nodes it passes and where along it they are."""
    points: np.ndarray                       # (N, 2) map frame
    s: np.ndarray                            # (N,) arc length
    nodes: list = field(default_factory=list)        # graph node ids passed, in order
    node_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    edges: list = field(default_factory=list)        # (edge_id, forward) in order
    length: float = 0.0
    point_edge: np.ndarray = field(default_factory=lambda: np.zeros(0, int))   # (N,) edge id under each point
    point_fwd: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))   # (N,) driven u -> v there


def project_progress(route: Route, point, s_prev: float, back: float = 10.0, ahead: float = 60.0) -> tuple[float, float]:
    """(arc length of the nearest route point within [s_prev - back, s_prev + ahead], distance to it)."""
    p = route.points
    lo = np.searchsorted(route.s, s_prev - back, side="left")
    hi = np.searchsorted(route.s, s_prev + ahead, side="right")
    lo, hi = max(lo - 1, 0), min(max(hi, lo + 2), len(p))
    a, b = p[lo:hi - 1], p[lo + 1:hi]
    if len(a) == 0:
        return float(route.s[-1]), float(np.linalg.norm(p[-1] - point))
    t, d, _, L2 = project_on_segments(point, a, b)
    i = int(np.argmin(d))
    return float(route.s[lo + i] + t[i] * np.sqrt(L2[i])), float(d[i])


class RoadGraph:
    """Directed adjacency of an SDMap with Euclidean weights, plus an edge-projection index."""

    def __init__(self, sd_map: SDMap, waypoint_step: float = 1.0, max_turn_deg: float = 135.0,
                 turn_span: float = 10.0):
        if not (0.0 < max_turn_deg <= 180.0 and 0 < turn_span < np.inf and 0 < waypoint_step < np.inf):
            raise ConfigError(f"RoadGraph: max_turn_deg must be in (0, 180] (got {max_turn_deg}) and "
                             f"turn_span > 0 m (got {turn_span}), waypoint_step > 0 m (got {waypoint_step})")
        self.map = sd_map
        self.waypoint_step = waypoint_step
        self.max_turn_deg = float(max_turn_deg)
        self.min_turn_cos = float(np.cos(np.radians(max_turn_deg)))
        self.turn_span = float(turn_span)
        self.node_degree = sd_map.degree()
        self.xy = {n: node.xy for n, node in sd_map.nodes.items()}
        self.adj: dict[int, list[tuple[int, float, int, bool]]] = {n: [] for n in sd_map.nodes}
        self.lengths = np.array([e.length for e in sd_map.edges])
        for e in sd_map.edges:
            self.adj[e.u].append((e.v, self.lengths[e.id], e.id, True))
            if not e.oneway:
                self.adj[e.v].append((e.u, self.lengths[e.id], e.id, False))
        self.dep_u = np.array([self._departure(e, True) for e in sd_map.edges]).reshape(-1, 2)
        self.dep_v = np.array([self._departure(e, False) for e in sd_map.edges]).reshape(-1, 2)
        segs_a, segs_b, seg_edge, seg_s0 = [], [], [], []
        for e in sd_map.edges:
            p = e.polyline
            segs_a.append(p[:-1])
            segs_b.append(p[1:])
            seg_edge.append(np.full(len(p) - 1, e.id))
            seg_s0.append(arc_length(p)[:-1])
        self.seg_a = np.concatenate(segs_a)
        self.seg_b = np.concatenate(segs_b)
        self.seg_edge = np.concatenate(seg_edge)
        self.seg_s0 = np.concatenate(seg_s0)

    def project(self, point, heading: float | None = None, heading_weight: float = 5.0,
                edge_id: int | None = None) -> EdgeProjection:
        """Nearest edge point; with a heading, edges across it are penalised (m per unit 1-|cos|);
        with ``edge_id``, the nearest point of that edge only."""
        p = np.asarray(point, dtype=float).reshape(-1)
        if p.shape != (2,) or not np.all(np.isfinite(p)):
            raise RouteError(f"point {np.asarray(point).tolist()}: expected a finite map-frame (x, y)", "invalid_input")
        if heading is not None and not np.isfinite(heading):
            raise RouteError(f"heading {heading!r}: expected a finite angle (rad)", "invalid_input")
        sel = np.flatnonzero(self.seg_edge == edge_id) if edge_id is not None else slice(None)
        seg_a, seg_b = self.seg_a[sel], self.seg_b[sel]
        if len(seg_a) == 0:
            raise RouteError(f"edge {edge_id} is not in the road graph")
        t, d, ab, L2 = project_on_segments(p, seg_a, seg_b)
        score = d
        if heading is not None:
            u = ab / np.sqrt(L2)[:, None]
            score = d + heading_weight * (1 - np.abs(u @ np.array([np.cos(heading), np.sin(heading)])))
        i = int(np.argmin(score))
        tangent = ab[i] / np.sqrt(L2[i])
        return EdgeProjection(int(self.seg_edge[sel][i]), float(self.seg_s0[sel][i] + t[i] * np.sqrt(L2[i])),
                              float(d[i]), tangent)

    # ---- turns --------------------------------------------------------------------------
    def _departure(self, e, from_u: bool) -> np.ndarray:
        """Unit vector leaving one end of an edge along it, over its first ``turn_span`` metres."""
        p = e.polyline if from_u else e.polyline[::-1]
        s = arc_length(p)
        q = point_at(p, s, min(self.turn_span, s[-1]))
        d = q - p[0]
        n = float(np.linalg.norm(d))
        return d / n if n > 1e-9 else np.zeros(2)

    def turn_allowed(self, node: int, e_in: int, fwd_in: bool, e_out: int, fwd_out: bool) -> bool:
        """May a car arriving at ``node`` along (e_in, fwd_in) leave along (e_out, fwd_out)?

        Never back along the edge it came by (a U-turn); at a junction (degree >= 3) not through a
        turn sharper than ``max_turn_deg``. A bend of the road itself (degree 2) is always driven."""
        if e_in < 0:
            return True
        if e_out == e_in and fwd_out != fwd_in and self.map.edges[e_in].u != self.map.edges[e_in].v:
            return False
        if self.node_degree[node] < 3:
            return True
        arrive = -(self.dep_v[e_in] if fwd_in else self.dep_u[e_in])
        leave = self.dep_u[e_out] if fwd_out else self.dep_v[e_out]
        return bool(arrive @ leave >= self.min_turn_cos)

    # ---- A* ------------------------------------------------------------------------------
    def astar(self, sources: dict[int, float], targets: dict[int, float],
              arrive: dict[int, tuple[int, bool]] | None = None,
              depart: dict[int, tuple[int, bool]] | None = None) -> tuple[list[int], float]:
        """A* from several start nodes (with initial costs) to several goal nodes (with final costs):
        (nodes passed, cost). ``arrive`` gives the (edge, forward) a source node is reached by and
        ``depart`` the (edge, forward) driven from a goal node on to the goal; turns at every node,
        these included, obey ``turn_allowed``."""
        nodes, _, cost, _ = self._search(sources, {n: [(c, (depart or {}).get(n))] for n, c in targets.items()},
                                      arrive or {})
        return nodes, cost

    def _search(self, sources, targets, arrive):
        """A* over directed edges: a state is (node, edge it was reached by, direction), so a turn
        limit holds at every node, not only the first. ``targets`` maps a goal node to its
        [(final cost, departure or None)]. Returns (nodes, [(edge, forward)] between them, cost, the
        departure taken at the last node)."""
        goal_xy = np.array([self.xy[n] for n in targets])

        def h(n):   # admissible: straight line to the nearest goal node
            return float(np.min(np.linalg.norm(goal_xy - self.xy[n], axis=1)))

        g, parent, heap = {}, {}, []
        for n, c in sources.items():
            e, f = arrive.get(n, (-1, True))
            state = (n, e, f)
            g[state], parent[state] = c, None
            heap.append((c + h(n), c, state))
        heapq.heapify(heap)
        best_total, best_state, best_dep = np.inf, None, None
        closed = set()
        while heap:
            f_cost, c, state = heapq.heappop(heap)
            if f_cost >= best_total:
                break
            if state in closed:
                continue
            closed.add(state)
            n, e_in, fwd_in = state
            for c_goal, dep in targets.get(n, ()):
                if c + c_goal < best_total and (dep is None or self.turn_allowed(n, e_in, fwd_in, *dep)):
                    best_total, best_state, best_dep = c + c_goal, state, dep
            for m, w, eid, fwd in self.adj[n]:
                if not self.turn_allowed(n, e_in, fwd_in, eid, fwd):
                    continue
                nxt, cm = (m, eid, fwd), c + w
                if cm < g.get(nxt, np.inf):
                    g[nxt], parent[nxt] = cm, state
                    heapq.heappush(heap, (cm + h(m), cm, nxt))
        if best_state is None:
            raise RouteError("goal unreachable from the start (disconnected graph, one-way streets "
                             f"or turns sharper than {self.max_turn_deg:.0f} deg)")
        chain = [best_state]
        while parent[chain[-1]] is not None:
            chain.append(parent[chain[-1]])
        chain.reverse()
        return [st[0] for st in chain], [(st[1], st[2]) for st in chain[1:]], float(best_total), best_dep

    def plan(self, start, start_heading: float, goal, goal_tolerance: float = 30.0,
             start_edge: tuple[int, bool] | None = None, start_tolerance: float = START_TOLERANCE_M) -> Route:
        """Shortest route (A*, Euclidean weights) from a pose to a goal point, both in the map frame.

        ``start_edge`` = (edge id, forward) fixes the start edge and its driving direction (the
        current route's edge under the vehicle); otherwise the pose is projected with its heading.
        A start farther than ``start_tolerance`` from the graph, or a non-finite start, heading or
        goal, raises ``RouteError`` (module docstring).
        """
        start = np.asarray(start, dtype=float).reshape(-1)[:2]
        goal = np.asarray(goal, dtype=float).reshape(-1)
        if start.shape != (2,) or goal.shape != (2,) or not (np.all(np.isfinite(start)) and np.all(np.isfinite(goal))
                                                              and np.isfinite(start_heading)):
            raise RouteError(f"start {start.tolist()}, heading {start_heading!r}, goal {goal.tolist()}: "
                             "expected finite map-frame coordinates and heading", "invalid_input")
        gp = self.project(goal)
        if gp.distance > goal_tolerance:
            raise RouteError(f"goal {np.round(goal, 1).tolist()} is {gp.distance:.1f} m from the road graph "
                             f"(more than goal_tolerance {goal_tolerance} m)", "goal_off_graph")
        near = self.project(start)
        if not near.distance <= start_tolerance:
            raise RouteError(f"start {np.round(start, 1).tolist()} is {near.distance:.1f} m from the road graph "
                             f"(more than start_tolerance {start_tolerance} m): the vehicle pose is not on this map",
                             "start_off_graph")
        if start_edge is not None:
            sp = self.project(start, edge_id=int(start_edge[0]))
            se = self.map.edges[sp.edge_id]
            allowed_fwd = bool(start_edge[1])
        else:
            sp = self.project(start, start_heading)
            se = self.map.edges[sp.edge_id]
            heading_vec = np.array([np.cos(start_heading), np.sin(start_heading)])
            # drive the start edge in the direction the vehicle faces; on a one-way, its own direction
            allowed_fwd = bool(float(sp.tangent @ heading_vec) >= 0) or se.oneway
        ge = self.map.edges[gp.edge_id]
        Ls, Lg = self.lengths[se.id], self.lengths[ge.id]
        # same edge, goal ahead: no graph search
        if se.id == ge.id and ((allowed_fwd and gp.s >= sp.s) or (not allowed_fwd and gp.s <= sp.s)):
            return self._build([(se.id, allowed_fwd, sp.s, gp.s)], [])
        first = se.v if allowed_fwd else se.u
        sources = {first: Ls - sp.s if allowed_fwd else sp.s}
        targets: dict[int, list] = {ge.u: [(gp.s, (ge.id, True))]}       # arrive at u, drive forward to s
        if not ge.oneway:
            targets.setdefault(ge.v, []).append((Lg - gp.s, (ge.id, False)))
        nodes, edges, _, last = self._search(sources, targets, {first: (se.id, allowed_fwd)})
        pieces = [(se.id, allowed_fwd, sp.s, Ls if allowed_fwd else 0.0)]
        for eid, fwd in edges:
            pieces.append((eid, fwd, 0.0 if fwd else self.lengths[eid], self.lengths[eid] if fwd else 0.0))
        fwd_goal = bool(last[1])          # left the goal node forward (from u) or backward (from v)
        pieces.append((ge.id, fwd_goal, 0.0 if fwd_goal else Lg, gp.s))
        return self._build(pieces, nodes)

    def _build(self, pieces, nodes) -> Route:
        """Route of pieces (edge, forward, s0, s1). ``nodes[k]`` is where piece k ends, so its
        station is that piece's end (not the nearest route point: a route that passes a junction
        twice, looping round a block to turn back, would give both passes one station)."""
        pts, edges, ends, piece_end = [], [], [], []
        for k, (eid, fwd, s0, s1) in enumerate(pieces):
            poly = self.map.edges[eid].polyline
            seg = _slice(poly, s0, s1)
            if len(seg) >= 2:
                if pts:
                    seg = seg[1:] if np.linalg.norm(seg[0] - pts[-1][-1]) < 1e-6 else seg
                pts.append(seg)
                edges.append((eid, fwd))
                ends.append(arc_length(np.concatenate(pts))[-1])      # arc length where this piece ends
            piece_end.append(ends[-1] if ends else 0.0)
        p = np.concatenate(pts) if pts else np.zeros((0, 2))
        if len(p) < 2:
            p = np.concatenate([p, p]) if len(p) else p
            q = np.zeros(len(p))
        else:
            p = resample_polyline(p, self.waypoint_step)   # dense waypoints for the local planners
            q = np.linspace(0.0, ends[-1], len(p))          # resample_polyline's arc-length stations
        s = arc_length(p) if len(p) else np.zeros(0)
        node_s = np.interp(piece_end[:len(nodes)], q, s) if len(s) else np.zeros(len(nodes))
        k = np.minimum(np.searchsorted(np.array(ends), q - 1e-9, side="left"), max(len(edges) - 1, 0))
        point_edge = np.array([edges[i][0] for i in k], dtype=int) if edges else np.zeros(len(p), int)
        point_fwd = np.array([edges[i][1] for i in k], dtype=bool) if edges else np.ones(len(p), bool)
        return Route(p, s, list(nodes), np.asarray(node_s, dtype=float), edges, float(s[-1]) if len(s) else 0.0,
                     point_edge, point_fwd)


def _slice(poly: np.ndarray, s0: float, s1: float) -> np.ndarray:
    """The part of a polyline between arc lengths s0 and s1 (reversed if s1 < s0)."""
    s = arc_length(poly)
    lo, hi = min(s0, s1), max(s0, s1)
    inner = (s > lo) & (s < hi)
    seg = np.vstack([point_at(poly, s, lo), poly[inner], point_at(poly, s, hi)])
    return seg if s1 >= s0 else seg[::-1]

