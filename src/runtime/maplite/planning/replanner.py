"""Fast replanning, thesis 3.3.4 Algorithm 1: A* only when there is no route or the car left it.

``FastReplanner.step``: with no route, run A* on the road graph
(src.runtime.maplite.planning.road_graph); otherwise ``fast_update`` re-expresses the stored
route with the newest registration (the path is kept in the map frame, so moving it is a rigid
transform of its points: no graph search) and only if the vehicle is farther than
``recalculate_threshold`` from it does A* run again.

Start edge of a full replan (A* while a route exists, e.g. the 'no smart replanning' ablation):
projecting the pose afresh near an intersection can snap it onto a side road and turn the car off
its route. As a real planner does, a vehicle still on its route (within the threshold, heading
along it) starts the new search from the route's own edge at its current progress, in the route's
direction; only a vehicle that has left the route is projected with its pose and heading.

Faults: no route gives an empty route with a status from ``step`` that says why, and the mission
then stops: 'no_route: ...' (goal off the graph or unreachable), 'off_graph: ...' (the vehicle
pose is farther than ``start_tolerance`` from the graph: its localization, not the map, is wrong)
and 'invalid_pose: ...' (a non-finite pose, goal or map -> planning-frame transform; ours: a NaN
transform used to give an all-NaN path with status 'planned'). ``failure`` keeps the
``RouteError.kind`` of the last failure ('' after a success).
"""

from __future__ import annotations

import numpy as np

from src.geometry.polyline import distance_to_polyline
from src.geometry.se2 import transform_points
from src.runtime.maplite.planning.road_graph import START_TOLERANCE_M, RoadGraph, Route, RouteError, project_progress

FAILURE_STATUS = {"start_off_graph": "off_graph", "invalid_input": "invalid_pose"}   # else 'no_route'


def fast_update(route: Route, map_to_frame) -> np.ndarray:
    """Algorithm 1 fast_update: the stored route's waypoints in the newest registered frame."""
    return transform_points(map_to_frame, route.points)


class FastReplanner:
    """Algorithm 1: A* only when there is no route or the vehicle has deviated from it.

    ``step`` takes the goal and vehicle pose in the map frame (the registration's estimate) and
    the current map -> planning-frame transform; returns (path in the planning frame, status)
    where status is 'planned' | 'fast_update' | 'replanned' | 'no_route: ...' | 'off_graph: ...' |
    'invalid_pose: ...' (module docstring). With ``smart=False``
    it replans with A* on every call (the 'no smart replanning' ablation of 3.4.4).
    """

    def __init__(self, graph: RoadGraph, recalculate_threshold: float = 8.0, goal_tolerance: float = 30.0,
                 smart: bool = True, start_tolerance: float = START_TOLERANCE_M):
        self.graph = graph
        self.recalculate_threshold = recalculate_threshold
        self.goal_tolerance = goal_tolerance
        self.start_tolerance = start_tolerance
        self.smart = smart
        self.failure = ""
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
        self.route = self.graph.plan(pose_map[:2], pose_map[2], goal, self.goal_tolerance, start_edge=edge,
                                     start_tolerance=self.start_tolerance)
        self.progress = 0.0
        return self.route

    def step(self, goal, pose_map, map_to_frame) -> tuple[np.ndarray | None, str]:
        try:
            pose_map = np.asarray(pose_map, dtype=float).reshape(-1)
            T = np.asarray(map_to_frame, dtype=float).reshape(-1)
            goal_a = np.asarray(goal, dtype=float).reshape(-1)
            if pose_map.shape != (3,) or T.shape != (3,) or goal_a.shape != (2,) or not (
                    np.all(np.isfinite(pose_map)) and np.all(np.isfinite(T)) and np.all(np.isfinite(goal_a))):
                raise RouteError(f"pose {pose_map.tolist()}, map->frame transform {T.tolist()}, goal "
                                 f"{goal_a.tolist()}: expected finite (x, y, theta), (x, y, theta) and (x, y)",
                                 "invalid_input")
            status = self._step(goal_a, pose_map, T)
            self.failure = ""
            return status
        except RouteError as exc:
            self.stats["failed"] += 1
            if exc.kind != "invalid_input":      # a NaN pose is transient: the route stays for the next scan
                self.route = None
            self.failure = exc.kind
            return None, f"{FAILURE_STATUS.get(exc.kind, 'no_route')}: {exc}"

    def _step(self, goal, pose_map, map_to_frame) -> tuple[np.ndarray, str]:
        if self.route is None or not self.smart:
            self._astar(pose_map, goal, keep_edge=True)
            return fast_update(self.route, map_to_frame), "planned"
        self.stats["fast_update"] += 1
        path = fast_update(self.route, map_to_frame)
        self.progress, _ = project_progress(self.route, np.asarray(pose_map[:2], dtype=float), self.progress)
        if distance_to_polyline(np.asarray(pose_map[:2]), self.route.points) > self.recalculate_threshold:
            self._astar(pose_map, goal, keep_edge=False)
            return fast_update(self.route, map_to_frame), "replanned"
        return path, "fast_update"

