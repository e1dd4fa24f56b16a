"""Route planning on the registered SD map with fast replanning (thesis 3.3.4, Algorithm 1).

The map becomes a directed graph (both directions unless one-way) with Euclidean edge weights
(polyline lengths); A* with the straight-line heuristic finds the shortest route. A route starts
and ends part-way along edges: the vehicle pose and the goal are projected onto the nearest edge,
and only the direction that agrees with the vehicle heading is allowed at the start (no U-turns).
Nor may the search leave its first node back along the start edge (or end on the start edge from
that node): a car stopped just before a junction (at a goal there) would otherwise get a route
that drives 3 m on and then U-turns back the way it came, which it cannot drive; it stops and
crawls at the "road ends" rule until the goal times out.

Algorithm 1 (``FastReplanner.step``): with no route, run A*; otherwise ``fast_update`` re-expresses
the stored route with the newest registration (the path is kept in the map frame, so moving it is
a rigid transform of its points: no graph search) and only if the vehicle is farther than
``recalculate_threshold`` from it does A* run again.

Start edge of a full replan (A* while a route exists, e.g. the 'no smart replanning' ablation):
projecting the pose afresh near an intersection can snap it onto a side road and turn the car off
its route. As a real planner does, a vehicle still on its route (within the threshold, heading
along it) starts the new search from the route's own edge at its current progress, in the route's
direction; only a vehicle that has left the route is projected with its pose and heading.

Faults: a goal farther than ``goal_tolerance`` from every edge (off the graph), or a goal in
another component / behind one-way streets (unreachable), gives ``RouteError`` from ``plan`` and
an empty route with a status from ``FastReplanner.step``: the mission then stops.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass, field

import numpy as np

from src.data.maps.sd_map import SDMap, resample_polyline
from src.estimators.se2 import transform_points


class RouteError(RuntimeError):
    """No route: the goal is off the road graph or unreachable from the start."""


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
    ab = b - a
    L2 = np.maximum((ab ** 2).sum(1), 1e-12)
    t = np.clip(((point - a) * ab).sum(1) / L2, 0, 1)
    d = np.linalg.norm(a + t[:, None] * ab - point, axis=1)
    i = int(np.argmin(d))
    return float(route.s[lo + i] + t[i] * np.sqrt(L2[i])), float(d[i])


def _cumlen(p: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])


class RoadGraph:
    """Directed adjacency of an SDMap with Euclidean weights, plus an edge-projection index."""

    def __init__(self, sd_map: SDMap, waypoint_step: float = 1.0):
        self.map = sd_map
        self.waypoint_step = waypoint_step
        self.xy = {n: node.xy for n, node in sd_map.nodes.items()}
        self.adj: dict[int, list[tuple[int, float, int, bool]]] = {n: [] for n in sd_map.nodes}
        self.lengths = np.array([e.length for e in sd_map.edges])
        for e in sd_map.edges:
            self.adj[e.u].append((e.v, self.lengths[e.id], e.id, True))
            if not e.oneway:
                self.adj[e.v].append((e.u, self.lengths[e.id], e.id, False))
        segs_a, segs_b, seg_edge, seg_s0 = [], [], [], []
        for e in sd_map.edges:
            p = e.polyline
            segs_a.append(p[:-1])
            segs_b.append(p[1:])
            seg_edge.append(np.full(len(p) - 1, e.id))
            seg_s0.append(_cumlen(p)[:-1])
        self.seg_a = np.concatenate(segs_a)
        self.seg_b = np.concatenate(segs_b)
        self.seg_edge = np.concatenate(seg_edge)
        self.seg_s0 = np.concatenate(seg_s0)

    def project(self, point, heading: float | None = None, heading_weight: float = 5.0,
                edge_id: int | None = None) -> EdgeProjection:
        """Nearest edge point; with a heading, edges across it are penalised (m per unit 1-|cos|);
        with ``edge_id``, the nearest point of that edge only."""
        p = np.asarray(point, dtype=float)
        sel = np.flatnonzero(self.seg_edge == edge_id) if edge_id is not None else slice(None)
        seg_a, seg_b = self.seg_a[sel], self.seg_b[sel]
        if len(seg_a) == 0:
            raise RouteError(f"edge {edge_id} is not in the road graph")
        ab = seg_b - seg_a
        L2 = np.maximum((ab ** 2).sum(1), 1e-12)
        t = np.clip(((p - seg_a) * ab).sum(1) / L2, 0.0, 1.0)
        foot = seg_a + t[:, None] * ab
        d = np.linalg.norm(foot - p, axis=1)
        score = d
        if heading is not None:
            u = ab / np.sqrt(L2)[:, None]
            score = d + heading_weight * (1 - np.abs(u @ np.array([np.cos(heading), np.sin(heading)])))
        i = int(np.argmin(score))
        tangent = ab[i] / np.sqrt(L2[i])
        return EdgeProjection(int(self.seg_edge[sel][i]), float(self.seg_s0[sel][i] + t[i] * np.sqrt(L2[i])),
                              float(d[i]), tangent)

    # ---- A* ------------------------------------------------------------------------------
    def astar(self, sources: dict[int, float], targets: dict[int, float], banned: dict[int, int] | None = None,
              target_edge: int | None = None) -> tuple[list[int], float]:
        """A* from several start nodes (with initial costs) to several goal nodes (with final costs).

        ``banned`` maps a source node to the edge the vehicle reaches it by (its start edge): that
        edge may not be the first one taken, nor, as ``target_edge``, the last piece to a goal on it,
        from that source. Either would be a U-turn at the first node, which the car cannot make."""
        banned = banned or {}
        goal_xy = np.array([self.xy[n] for n in targets])

        def h(n):   # admissible: straight line to the nearest goal node
            return float(np.min(np.linalg.norm(goal_xy - self.xy[n], axis=1)))

        g = dict(sources)
        parent: dict[int, int | None] = {n: None for n in sources}
        heap = [(c + h(n), c, n) for n, c in sources.items()]
        heapq.heapify(heap)
        best_total, best_node = np.inf, None
        closed = set()
        while heap:
            f, c, n = heapq.heappop(heap)
            if f >= best_total:
                break
            if n in closed:
                continue
            closed.add(n)
            u_turn = parent[n] is None and n in banned
            if n in targets and c + targets[n] < best_total and not (u_turn and banned[n] == target_edge):
                best_total, best_node = c + targets[n], n
            for m, w, eid, _ in self.adj[n]:
                if u_turn and eid == banned[n]:
                    continue
                cm = c + w
                if cm < g.get(m, np.inf):
                    g[m] = cm
                    parent[m] = n
                    heapq.heappush(heap, (cm + h(m), cm, m))
        if best_node is None:
            raise RouteError("goal unreachable from the start (disconnected graph or one-way streets)")
        path = [best_node]
        while parent[path[-1]] is not None:
            path.append(parent[path[-1]])
        return path[::-1], float(best_total)

    def _edge_between(self, a: int, b: int, banned: int | None = None) -> tuple[int, bool]:
        best = None
        for m, w, eid, fwd in self.adj[a]:
            if m == b and eid != banned and (best is None or w < best[0]):
                best = (w, eid, fwd)
        return best[1], best[2]

    def plan(self, start, start_heading: float, goal, goal_tolerance: float = 30.0,
             start_edge: tuple[int, bool] | None = None) -> Route:
        """Shortest route (A*, Euclidean weights) from a pose to a goal point, both in the map frame.

        ``start_edge`` = (edge id, forward) fixes the start edge and its driving direction (the
        current route's edge under the vehicle); otherwise the pose is projected with its heading.
        """
        gp = self.project(goal)
        if gp.distance > goal_tolerance:
            raise RouteError(f"goal {np.round(goal, 1).tolist()} is {gp.distance:.1f} m from the road graph "
                             f"(more than goal_tolerance {goal_tolerance} m)")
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
        sources = {se.v: Ls - sp.s} if allowed_fwd else {se.u: sp.s}
        banned = {n: se.id for n in sources}         # no U-turn at the first node (back along se)
        targets = {}
        targets[ge.u] = gp.s                           # arrive at u, drive forward to s
        if not ge.oneway:
            targets[ge.v] = min(targets.get(ge.v, np.inf), Lg - gp.s)
        nodes, _ = self.astar(sources, targets, banned, target_edge=ge.id)
        pieces = [(se.id, allowed_fwd, sp.s, Ls if allowed_fwd else 0.0)]
        for k, (a, b) in enumerate(zip(nodes[:-1], nodes[1:])):
            eid, fwd = self._edge_between(a, b, banned.get(a) if k == 0 else None)
            pieces.append((eid, fwd, 0.0 if fwd else self.lengths[eid], self.lengths[eid] if fwd else 0.0))
        fwd_goal = nodes[-1] == ge.u      # arrived at u: drive u -> goal; at v: drive v -> goal
        pieces.append((ge.id, fwd_goal, 0.0 if fwd_goal else Lg, gp.s))
        return self._build(pieces, nodes)

    def _build(self, pieces, nodes) -> Route:
        pts, node_s, edges, ends = [], [], [], []
        for k, (eid, fwd, s0, s1) in enumerate(pieces):
            poly = self.map.edges[eid].polyline
            seg = _slice(poly, s0, s1)
            if len(seg) < 2:
                continue
            if pts:
                seg = seg[1:] if np.linalg.norm(seg[0] - pts[-1][-1]) < 1e-6 else seg
            pts.append(seg)
            edges.append((eid, fwd))
            ends.append(_cumlen(np.concatenate(pts))[-1])      # arc length where this piece ends
        p = np.concatenate(pts) if pts else np.zeros((0, 2))
        if len(p) < 2:
            p = np.concatenate([p, p]) if len(p) else p
            q = np.zeros(len(p))
        else:
            p = resample_polyline(p, self.waypoint_step)   # dense waypoints for the local planners
            q = np.linspace(0.0, ends[-1], len(p))          # resample_polyline's arc-length stations
        s = _cumlen(p) if len(p) else np.zeros(0)
        for n in nodes:
            d = np.linalg.norm(p - self.xy[n], axis=1)
            node_s.append(s[int(np.argmin(d))])
        k = np.minimum(np.searchsorted(np.array(ends), q - 1e-9, side="left"), max(len(edges) - 1, 0))
        point_edge = np.array([edges[i][0] for i in k], dtype=int) if edges else np.zeros(len(p), int)
        point_fwd = np.array([edges[i][1] for i in k], dtype=bool) if edges else np.ones(len(p), bool)
        return Route(p, s, list(nodes), np.array(node_s), edges, float(s[-1]) if len(s) else 0.0,
                     point_edge, point_fwd)


def _slice(poly: np.ndarray, s0: float, s1: float) -> np.ndarray:
    """The part of a polyline between arc lengths s0 and s1 (reversed if s1 < s0)."""
    s = _cumlen(poly)
    lo, hi = min(s0, s1), max(s0, s1)
    inner = (s > lo) & (s < hi)
    a = np.array([np.interp(lo, s, poly[:, 0]), np.interp(lo, s, poly[:, 1])])
    b = np.array([np.interp(hi, s, poly[:, 0]), np.interp(hi, s, poly[:, 1])])
    seg = np.vstack([a, poly[inner], b])
    return seg if s1 >= s0 else seg[::-1]


def fast_update(route: Route, map_to_frame) -> np.ndarray:
    """Algorithm 1 fast_update: the stored route's waypoints in the newest registered frame."""
    return transform_points(map_to_frame, route.points)


def distance_to_path(point, path: np.ndarray) -> float:
    """Distance from a point to a polyline."""
    a, b = path[:-1], path[1:]
    ab = b - a
    L2 = np.maximum((ab ** 2).sum(1), 1e-12)
    t = np.clip(((point - a) * ab).sum(1) / L2, 0, 1)
    return float(np.min(np.linalg.norm(a + t[:, None] * ab - point, axis=1))) if len(a) else np.inf


class FastReplanner:
    """Algorithm 1: A* only when there is no route or the vehicle has deviated from it.

    ``step`` takes the goal and vehicle pose in the map frame (the registration's estimate) and
    the current map -> planning-frame transform; returns (path in the planning frame, status)
    where status is 'planned' | 'fast_update' | 'replanned' | 'no_route: ...'. With ``smart=False``
    it replans with A* on every call (the 'no smart replanning' ablation of 3.4.4).
    """

    def __init__(self, graph: RoadGraph, recalculate_threshold: float = 8.0, goal_tolerance: float = 30.0,
                 smart: bool = True):
        self.graph = graph
        self.recalculate_threshold = recalculate_threshold
        self.goal_tolerance = goal_tolerance
        self.smart = smart
        self.route: Route | None = None
        self.progress = 0.0          # vehicle's arc length along ``route``
        self.stats = {"astar": 0, "fast_update": 0, "failed": 0, "start_on_route": 0}

    def reset(self) -> None:
        self.route = None
        self.progress = 0.0

    def start_edge(self, pose_map) -> tuple[int, bool] | None:
        """The current route's (edge, direction) under the vehicle, if it is still on the route
        (within the threshold at its progress, heading within 90 degrees of the route's)."""
        r = self.route
        if r is None or len(r.point_edge) != len(r.points) or len(r.points) < 2:
            return None
        s, d = project_progress(r, np.asarray(pose_map[:2], dtype=float), self.progress)
        i = int(np.clip(np.searchsorted(r.s, s, side="right") - 1, 0, len(r.points) - 2))
        tangent = r.points[i + 1] - r.points[i]
        along = float(tangent @ np.array([np.cos(pose_map[2]), np.sin(pose_map[2])]))
        if d > self.recalculate_threshold or along <= 0:
            return None
        return int(r.point_edge[i]), bool(r.point_fwd[i])

    def _astar(self, pose_map, goal, keep_edge: bool) -> Route | None:
        self.stats["astar"] += 1
        edge = self.start_edge(pose_map) if keep_edge else None
        self.stats["start_on_route"] += edge is not None
        self.route = self.graph.plan(pose_map[:2], pose_map[2], goal, self.goal_tolerance, start_edge=edge)
        self.progress = 0.0
        return self.route

    def step(self, goal, pose_map, map_to_frame) -> tuple[np.ndarray | None, str]:
        try:
            if self.route is None or not self.smart:
                self._astar(pose_map, goal, keep_edge=True)
                return fast_update(self.route, map_to_frame), "planned"
            self.stats["fast_update"] += 1
            path = fast_update(self.route, map_to_frame)
            self.progress, _ = project_progress(self.route, np.asarray(pose_map[:2], dtype=float), self.progress)
            if distance_to_path(np.asarray(pose_map[:2]), self.route.points) > self.recalculate_threshold:
                self._astar(pose_map, goal, keep_edge=False)
                return fast_update(self.route, map_to_frame), "replanned"
            return path, "fast_update"
        except RouteError as exc:
            self.stats["failed"] += 1
            self.route = None
            return None, f"no_route: {exc}"


def networkx_astar_length(graph: RoadGraph, a: int, b: int) -> float:
    """Reference A* with networkx (for the benchmark and the known-answer test)."""
    import networkx as nx

    G = nx.DiGraph()
    for n, nbrs in graph.adj.items():
        for m, w, _, _ in nbrs:
            if not G.has_edge(n, m) or G[n][m]["weight"] > w:
                G.add_edge(n, m, weight=w)
    h = lambda u, v: float(np.linalg.norm(graph.xy[u] - graph.xy[v]))
    return float(nx.astar_path_length(G, a, b, heuristic=h, weight="weight"))
