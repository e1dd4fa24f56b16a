"""Mission finite state machine of MapLite (thesis 3.3.4, last paragraph).

The route is broken into sub-tasks: wait for a goal, drive to the next intersection, make the
route's choice there (left / right / straight), and stop at the goal.

    WAIT_GOAL --set_goal--> DRIVE <--passed--> INTERSECTION
    DRIVE --remaining < goal_radius and stopped--> ARRIVED (then WAIT_GOAL on the next goal)

``remaining`` is measured to the stop point: the route's end, or ``stop_offset`` before it when the
goal lies in a junction (the stack sets it). A car that stops in the middle of a junction must
start the next route with a turn from standstill inside it, which a car with a 4.4 m turning
radius cannot make on 5-7 m roads (it sweeps over the corner); stopped before the junction it has
the room a driver keeps at a stop line.
    any --no route (goal off the graph / unreachable)--> STOPPED (retried every tick, back to DRIVE)

Progress along the route is the vehicle's projection onto it, searched in a window around the
last progress so that a route that passes near itself is not short-cut.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from src.runtime.maplite.planning.road_graph import Route, project_progress

WAIT_GOAL, DRIVE, INTERSECTION, ARRIVED, STOPPED = "WAIT_GOAL", "DRIVE", "INTERSECTION", "ARRIVED", "STOPPED"


def manoeuvre(route: Route, s_node: float, span: float = 10.0) -> str:
    """'left' | 'right' | 'straight' from the route heading before and after a node."""
    def heading(s0, s1):
        x = np.interp([s0, s1], route.s, route.points[:, 0])
        y = np.interp([s0, s1], route.s, route.points[:, 1])
        return np.arctan2(y[1] - y[0], x[1] - x[0])
    d = (heading(s_node, s_node + span) - heading(s_node - span, s_node) + np.pi) % (2 * np.pi) - np.pi
    return "straight" if abs(d) < np.radians(30) else ("left" if d > 0 else "right")


@dataclass
class MissionFSM:
    intersection_radius: float = 12.0   # ours: distance to an intersection node that starts the sub-task
    goal_radius: float = 3.0            # ours
    stop_offset: float = 0.0            # the car stops this far before the route's end (a goal in a junction)
    stopped_speed: float = 0.3          # ours
    state: str = WAIT_GOAL
    goal: np.ndarray | None = None
    progress: float = 0.0
    next_node: int = 0
    current_manoeuvre: str = ""
    traversals: list = field(default_factory=list)   # (node id, manoeuvre)
    reason: str = ""

    def set_goal(self, goal) -> None:
        self.goal = np.asarray(goal, dtype=float)
        self.state, self.progress, self.next_node, self.reason = DRIVE, 0.0, 0, ""
        self.stop_offset = 0.0

    def new_route(self) -> None:
        """A (re)planned route starts at the vehicle: restart progress along it."""
        self.progress, self.next_node = 0.0, 0

    def fail(self, reason: str) -> None:
        if self.goal is not None and self.state != ARRIVED:
            self.state, self.reason = STOPPED, reason

    def update(self, route: Route | None, pose_map, speed: float, intersection_nodes: set | None = None) -> str:
        if self.state in (WAIT_GOAL, ARRIVED) or self.goal is None:
            return self.state
        if route is None or len(route.points) < 2:
            self.state = STOPPED
            return self.state
        if not (np.all(np.isfinite(np.asarray(pose_map, dtype=float)[:2])) and np.isfinite(speed)):
            return self.state            # ours: a non-finite pose or speed says nothing about progress
        if self.state == STOPPED:
            self.state, self.reason = DRIVE, ""
        self.progress, off = project_progress(route, np.asarray(pose_map[:2]), self.progress)
        remaining = route.length - self.progress - self.stop_offset
        # intersections passed: node_s behind the vehicle by more than the radius, the vehicle on
        # the route (a pose far off it, replanned on every scan, would pass nodes it never reached)
        # and not the node just counted (a replanned route can start before it)
        while (off <= self.intersection_radius and self.next_node < len(route.nodes)
               and route.node_s[self.next_node] < self.progress - self.intersection_radius):
            node = route.nodes[self.next_node]
            counted = bool(self.traversals) and self.traversals[-1][0] == node
            if (intersection_nodes is None or node in intersection_nodes) and not counted:
                self.traversals.append((node, manoeuvre(route, route.node_s[self.next_node])))
            self.next_node += 1
        self.state = DRIVE
        if self.next_node < len(route.nodes) and abs(route.node_s[self.next_node] - self.progress) < self.intersection_radius:
            node = route.nodes[self.next_node]
            if intersection_nodes is None or node in intersection_nodes:
                self.state = INTERSECTION
                self.current_manoeuvre = manoeuvre(route, route.node_s[self.next_node])
        if remaining < self.goal_radius and speed < self.stopped_speed:
            self.state = ARRIVED
        return self.state

    def remaining(self, route: Route | None) -> float | None:
        """Distance left to where the car stops: the route's end less ``stop_offset``."""
        return None if route is None else float(route.length - self.progress - self.stop_offset)

    def stop_point(self, route: Route) -> np.ndarray:
        """Where on ``route`` the car stops (map frame)."""
        s = max(route.length - self.stop_offset, 0.0)
        return np.array([np.interp(s, route.s, route.points[:, 0]), np.interp(s, route.s, route.points[:, 1])])
