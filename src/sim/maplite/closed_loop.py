"""Closed-loop runs of MapLite (or a reference driver) in the MapLite world (thesis 3.4.1-3.4.4).

``Scenario`` holds what every run shares (SD map, true roads, distance transform, road graph).
``drive`` runs one vehicle through a list of goals: sensors -> MapLiteStack (or the reference
driver) -> PID actuator commands -> kinematic bicycle, at ``dt``; lidar scans every ``scan_period``.
The stack's compute time is emulated by src/sim/maplite/latency.py (``SimParams`` latencies, all
zero by default: paths apply at once).

A road departure (rear-axle centre farther than the road's half width from the true centreline)
is an intervention (3.4.4): it is counted and the safety driver puts the car back on the nearest
true centreline point, heading along the road; the odometry sees that manual correction (it is
applied to the car's odometry too). The log has the true path, the odometry-only path (GPS start +
dead reckoning, Fig. 3-4), the map RMSE before/after registration (Fig. 3-5), intersection
traversals and stack faults.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from src.maps.sd_map import SDMap, resample_polyline
from src.runtime.maplite.localization.road_distance_map import RoadDistanceMap
from src.geometry.se2 import between, compose, inverse, to_frame, transform_points
from src.geometry.angles import angle_diff
from src.runtime.maplite.stack import MapLiteStack, StackParams
from src.runtime.maplite.planning.mission import ARRIVED
from src.runtime.control.pid import PID
from src.runtime.control.pure_pursuit import PurePursuit
from src.runtime.maplite.planning.road_graph import RoadGraph, RouteError
from src.runtime.control.speed_control import DynamicSpeedController, speed_law
from src.sim.maplite.latency import ComputeLatency, DelayedPipeline
from src.sim.maplite.sensors import Lidar, Odometer, SensorParams, gps_fix
from src.sim.maplite.vehicle import Vehicle, VehicleParams
from src.sim.maplite.world import TrueRoads, WorldParams


@dataclass
class SimParams:
    dt: float = 0.05                 # ours: control / odometry period (20 Hz)
    scan_period: float = 0.1         # ours: 10 Hz lidar (HDL-64)
    rmse_period: float = 1.0         # ours: Fig. 3-5 sampling
    rmse_range: float = 30.0         # 3.4.3: RMSE over the map in sensor range
    goal_timeout: float = 600.0      # ours: give up a goal after this long
    stuck_timeout: float = 20.0      # ours: stopped this long without arriving -> next goal
    max_failed_goals: int = 10       # ours: this many goals in a row given up within 5 m of each other -> end the run
    intervention_cooldown: float = 3.0   # ours
    reference_wander_std: float = 0.3    # ours: human lateral wander (m)
    reference_wander_length: float = 40.0  # ours: its along-road correlation length (m)
    dropouts: tuple = ()             # ((t0, t1), ...) odometry outage windows (s)
    perception_latency: float = 0.0  # emulated compute time (latency.py): s per scan for registration +
                                     # variational planner (ours: 20 ms in evaluate.py benchmark=maplite)
    fast_update_latency: float = 0.0   # s when only fast_update ran (3.3.4: 1.5 ms on the car)
    full_replan_latency: float = 0.0   # s when A* ran (3.3.4: 100 ms on the car)

    def latency(self) -> ComputeLatency:
        return ComputeLatency(self.perception_latency, self.fast_update_latency, self.full_replan_latency)


class Scenario:
    """The shared, expensive parts of a world: built once, used by many runs."""

    def __init__(self, sd_map: SDMap, world: WorldParams | None = None, seed: int = 0):
        self.map = sd_map
        self.roads = TrueRoads(sd_map, world, seed)
        self.dmap = RoadDistanceMap(sd_map, cell=0.5)
        self.graph = RoadGraph(sd_map)
        pts, _ = sd_map.sample_points(2.0)
        self.rmse_sd = pts
        self.rmse_true = pts + self.roads.field(pts)
        self.rmse_tree = cKDTree(self.rmse_true)
        self.intersections = {n for n, v in sd_map.nodes.items() if v.kind == "intersection"}

    def true_route(self, route_points_sd: np.ndarray, step: float = 1.0) -> np.ndarray:
        return self.roads.true_polyline(route_points_sd, step)

    def road_pose(self, point_true, heading_hint: float) -> np.ndarray:
        """The nearest true centreline point with the road's heading closest to ``heading_hint``."""
        _, i = self.roads.tree.query(point_true)
        j = i + 1 if i + 1 < len(self.roads.points) and self.roads.edge_of[i + 1] == self.roads.edge_of[i] else i - 1
        d = self.roads.points[max(i, j)] - self.roads.points[min(i, j)]
        h = float(np.arctan2(d[1], d[0]))
        if abs(angle_diff(h, heading_hint)) > np.pi / 2:
            h += np.pi
        return np.array([*self.roads.points[i], angle_diff(h, 0.0)])

    def route_pose(self, point_true, route_points_sd: np.ndarray, max_distance: float = 20.0) -> np.ndarray | None:
        """The nearest point of a route (map-frame points) on the true roads, facing along the route;
        None when the route passes farther than ``max_distance`` from ``point_true``."""
        true = self.true_route(route_points_sd, 1.0)
        if len(true) < 2:
            return None
        d = np.linalg.norm(true - np.asarray(point_true)[:2], axis=1)
        i = int(np.argmin(d))
        if d[i] > max_distance:
            return None
        a, b = (i, i + 1) if i + 1 < len(true) else (i - 1, i)
        step = true[b] - true[a]
        return np.array([*true[i], float(np.arctan2(step[1], step[0]))])

    def map_rmse(self, true_pose, est_pose) -> float:
        """RMSE (3.4.3) of the SD map as placed by the estimate, against the true roads in range."""
        idx = self.rmse_tree.query_ball_point(true_pose[:2], 30.0)
        if not idx:
            return np.nan
        T = compose(true_pose, inverse(est_pose))          # map frame -> world, as the car believes
        placed = transform_points(T, self.rmse_sd[idx])
        return float(np.sqrt(np.mean(np.sum((placed - self.rmse_true[idx]) ** 2, axis=1))))


class ReferenceDriver:
    """The reference (human-like) driver: pure pursuit on the true centreline of the route plus a
    slow lateral wander, with the same speed limits and actuators as MapLite."""

    def __init__(self, scenario: Scenario, params: StackParams, sim: SimParams, rng: np.random.Generator):
        self.s, self.p, self.sim, self.rng = scenario, params, sim, rng
        self.pursuit = PurePursuit(params.wheelbase, params.lookahead, params.max_steer)
        self.speed = DynamicSpeedController(params.speed, self.pursuit)
        self.steer_pid = PID(*params.steer_pid, u_min=-params.max_steer_rate, u_max=params.max_steer_rate)
        self.speed_pid = PID(*params.speed_pid, u_min=-params.max_brake, u_max=params.max_accel)
        self.path = None
        self.length = 0.0
        self.progress = 0.0

    def set_route(self, true_points: np.ndarray) -> None:
        p = resample_polyline(true_points, 1.0)
        n = len(p)
        # Ornstein-Uhlenbeck lateral offset along the path
        a = np.exp(-1.0 / self.sim.reference_wander_length)
        w = np.zeros(n)
        for i in range(1, n):
            w[i] = a * w[i - 1] + np.sqrt(1 - a * a) * self.rng.normal(0, self.sim.reference_wander_std)
        t = np.gradient(p, axis=0)
        t /= np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-9)
        normal = np.stack([-t[:, 1], t[:, 0]], axis=1)
        self.path = p + w[:, None] * normal
        self.length = float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)))
        self.progress = 0.0

    def control(self, pose, v, delta, dt):
        local = to_frame(pose, self.path)
        d = np.linalg.norm(local, axis=1)
        i = int(np.argmin(d))
        remaining = float(np.sum(np.linalg.norm(np.diff(self.path[i:], axis=0), axis=1)))
        self.progress = self.length - remaining
        cmd = self.pursuit.command(local[i:])
        cmd = 0.0 if cmd is None else cmd
        v_cmd = self.speed.command(local[i:], v, dt, s_stop=remaining)
        v_cmd = min(v_cmd, speed_law(cmd, self.p.speed.v_max, self.p.alpha))
        steer_rate = self.steer_pid.step(cmd, delta, dt)
        acc = self.speed_pid.step(v_cmd, v, dt)
        if v_cmd < 0.05 and v < 0.5:
            acc = -self.p.max_brake
        return steer_rate, acc, remaining


@dataclass
class RunLog:
    t: list = field(default_factory=list)
    true_xy: list = field(default_factory=list)
    odom_xy: list = field(default_factory=list)
    rmse_t: list = field(default_factory=list)
    rmse_before: list = field(default_factory=list)
    rmse_after: list = field(default_factory=list)
    interventions: list = field(default_factory=list)     # (t, x, y)
    goals_reached: int = 0
    goals_failed: int = 0
    traversals: list = field(default_factory=list)
    distance_m: float = 0.0
    faults: list = field(default_factory=list)
    counts: dict = field(default_factory=dict)
    routes_true: list = field(default_factory=list)
    aborted: str = ""                 # why the run ended before its distance / goals were done ("" = it did not)

    def summary(self) -> dict:
        rb, ra = np.array(self.rmse_before), np.array(self.rmse_after)
        ok = np.isfinite(rb) & np.isfinite(ra)
        return {"km": self.distance_m / 1000, "interventions": len(self.interventions),
                "intersections": len(self.traversals), "goals_reached": self.goals_reached,
                "goals_failed": self.goals_failed, "aborted": self.aborted,
                "rmse_before_mean": float(np.mean(rb[ok])) if ok.any() else np.nan,
                "rmse_after_mean": float(np.mean(ra[ok])) if ok.any() else np.nan,
                "rmse_reduction": float(1 - np.mean(ra[ok]) / np.mean(rb[ok])) if ok.any() else np.nan,
                "faults": len(self.faults)}


def drive(scenario: Scenario, start_pose, goals: list, params: StackParams | None = None,
          sim: SimParams | None = None, sensors: SensorParams | None = None, vehicle: VehicleParams | None = None,
          seed: int = 0, driver: str = "maplite", min_km: float | None = None, goal_sampler=None,
          max_time: float = 1e9, min_intersections: int = 0) -> RunLog:
    """Drive from ``start_pose`` (true world frame) through ``goals`` (map-frame points).

    ``goal_sampler(rng, pose_map) -> goal`` continues with random goals until ``min_km`` is driven
    and ``min_intersections`` intersections are traversed.
    """
    params = params or StackParams()
    sim = sim or SimParams()
    sensors = sensors or SensorParams()
    rng = np.random.default_rng(seed)
    veh = Vehicle(start_pose, vehicle or VehicleParams(wheelbase=params.wheelbase))
    odo = Odometer(sensors, rng)
    lidar = Lidar(scenario.roads, sensors, rng)
    init = gps_fix(start_pose, sensors, rng)
    log = RunLog()
    stack = ref = None
    if driver == "maplite":
        stack = MapLiteStack(scenario.map, init, params, distance_map=scenario.dmap, graph=scenario.graph, seed=seed)
        pipeline = DelayedPipeline(stack, sim.latency())
        odom0 = stack.odom_pose
    elif driver == "reference":
        ref = ReferenceDriver(scenario, params, sim, rng)
    else:
        raise ValueError(f"driver: {driver!r}, expected 'maplite' or 'reference'")
    goals = list(goals)
    goal_i, t, t_goal, t_stopped, last_intervention = 0, 0.0, 0.0, None, -1e9
    next_scan, next_rmse = 0.0, 0.0

    def start_goal() -> bool:
        nonlocal t_goal
        if goal_i >= len(goals):
            return False
        t_goal = t
        if stack is not None:
            if not stack.set_goal(goals[goal_i]):
                return False
            return True
        pose_map = veh.pose     # the reference driver knows where it is on the true map
        try:
            sd_route = scenario.graph.plan(_true_to_sd(scenario, pose_map[:2]), pose_map[2], goals[goal_i])
        except RouteError:
            return False
        true_pts = scenario.true_route(sd_route.points)
        ref.set_route(np.vstack([veh.pose[:2], true_pts]))
        ref.intersections = [n for n in sd_route.nodes if n in scenario.intersections]
        log.routes_true.append(true_pts)
        return True

    failed_in_a_row: list = []       # true positions of the goals given up in a row

    def give_up() -> bool:
        """Count a failed goal; True when the run must end: a car that gives up goal after goal
        without moving cannot go on (e.g. it faces a dead end it cannot turn in), so the run ends and
        says so instead of sampling goals forever."""
        log.goals_failed += 1
        failed_in_a_row.append(veh.pose[:2].copy())
        recent = np.array(failed_in_a_row[-sim.max_failed_goals:])
        if len(recent) >= sim.max_failed_goals and np.ptp(recent, axis=0).max() < 5.0:
            log.aborted = (f"stuck at {np.round(veh.pose[:2], 1).tolist()}: {sim.max_failed_goals} goals "
                           f"in a row given up without moving")
            return True
        return False

    def advance_goal(reached: bool) -> bool:
        nonlocal goal_i
        if reached:
            log.goals_reached += 1
            failed_in_a_row.clear()
            if ref is not None:
                log.traversals.extend(ref.intersections)
        elif give_up():
            return False
        goal_i += 1
        more = (min_km is None or log.distance_m / 1000 < min_km) or len(log.traversals) < min_intersections
        if goal_i >= len(goals) and goal_sampler is not None and more:
            goals.append(goal_sampler(rng, stack.map_pose() if stack is not None else veh.pose))
        while goal_i < len(goals) and not start_goal():
            if give_up():
                return False
            goal_i += 1
            if goal_i >= len(goals) and goal_sampler is not None:
                goals.append(goal_sampler(rng, stack.map_pose() if stack is not None else veh.pose))
        return goal_i < len(goals)

    if not start_goal() and not advance_goal(False):
        return log
    dropouts = [tuple(w) for w in sim.dropouts]
    prev_xy = veh.pose[:2].copy()
    while t < max_time:
        t += sim.dt
        v_meas = odo.wheel_speed(veh.v)
        w_meas = odo.yaw_rate(veh.yaw_rate)
        if stack is not None:
            if not any(a <= t < b for a, b in dropouts):
                stack.on_wheel_speed(t, v_meas)
                stack.on_imu(t, w_meas)
            if t >= next_scan:
                next_scan += sim.scan_period
                pts, labels, _ = lidar.scan(veh.pose)
                pipeline.on_scan(t, pts, labels)
            steer_rate, acc = pipeline.control(t, v_meas, veh.delta, sim.dt)
            state = stack.mission.state
            remaining = stack.mission.remaining(stack.replanner.route)
        else:
            steer_rate, acc, remaining = ref.control(veh.pose, veh.v, veh.delta, sim.dt)
            state = ARRIVED if remaining < 3.0 and veh.v < 0.3 else "DRIVE"
        veh.step(steer_rate, acc, sim.dt)
        xy = veh.pose[:2]
        log.distance_m += float(np.linalg.norm(xy - prev_xy))
        prev_xy = xy.copy()
        log.t.append(t)
        log.true_xy.append(xy.copy())
        if stack is not None:
            odom_only = compose(init, between(odom0, stack.odom_pose))
            log.odom_xy.append(odom_only[:2])
            if t >= next_rmse:
                next_rmse += sim.rmse_period
                log.rmse_t.append(t)
                log.rmse_before.append(scenario.map_rmse(veh.pose, odom_only))
                log.rmse_after.append(scenario.map_rmse(veh.pose, stack.map_pose()))
        # road departure -> intervention: the safety driver puts the car back on the road
        d, hw = scenario.roads.query(xy[None])
        if d[0] > hw[0] and t - last_intervention > sim.intervention_cooldown:
            last_intervention = t
            log.interventions.append((t, float(xy[0]), float(xy[1])))
            # as a safety driver does: back onto the road the car was meant to take (its route), or,
            # without one nearby, onto the nearest road (which may be a side road or a dead end)
            route = stack.replanner.route if stack is not None else None
            new = scenario.route_pose(xy, route.points) if route is not None and len(route.points) > 1 else None
            new = scenario.road_pose(xy, veh.theta) if new is None else new
            moved = between(veh.pose, new)
            veh.set_pose(new, speed=min(veh.v, 3.0))
            if stack is not None:
                stack.ekf.x[:3] = compose(stack.ekf.pose, moved)
        # mission bookkeeping
        if state == ARRIVED:
            if stack is not None:
                log.traversals.extend(stack.mission.traversals)
                stack.mission.traversals = []
            if not advance_goal(True):
                break
            t_stopped = None
            continue
        stuck = veh.v < 0.1 and state != ARRIVED
        t_stopped = (t_stopped if t_stopped is not None else t) if stuck else None
        if (t_stopped is not None and t - t_stopped > sim.stuck_timeout) or t - t_goal > sim.goal_timeout:
            if stack is not None:
                log.traversals.extend(stack.mission.traversals)
                stack.mission.traversals = []
            t_stopped = None
            if not advance_goal(False):
                break
    if stack is not None:
        log.faults = list(stack.faults)
        log.counts = dict(stack.counts, scans_skipped=pipeline.scans_skipped,
                          **{"ekf_" + k: v for k, v in stack.ekf.stats.items()})
    return log


def _true_to_sd(scenario: Scenario, xy) -> np.ndarray:
    """An SD-map point for a true-world point: the SD point whose displaced position is nearest."""
    _, i = scenario.roads.tree.query(xy)
    return scenario.roads.sd_points[i] + (np.asarray(xy) - scenario.roads.points[i])


class RandomGoalSampler:
    """Random destination (3.4.4): an intersection node (degree >= 3) at least ``min_distance`` away
    in the map frame, inside the road network's largest bridge-free (2-edge-connected) part. Why:
    a car stopped at a terminal, or anywhere beyond a bridge edge (a cul-de-sac, even one ending in
    a small loop or junction), can only leave by a U-turn, which neither the planner nor the car
    makes; routes between nodes of that part never cross a bridge (out and back is never shorter).
    A class (not a closure) so that benchmark jobs can be sent to worker processes."""

    def __init__(self, scenario: Scenario, min_distance: float = 400.0):
        import networkx as nx
        sd = scenario.map
        pairs = [(min(e.u, e.v), max(e.u, e.v)) for e in sd.edges if e.u != e.v]
        graph = nx.Graph(pairs)
        parallel = {p for p in pairs if pairs.count(p) > 1} if len(set(pairs)) < len(pairs) else set()
        bridges = [b for b in nx.bridges(graph) if (min(b), max(b)) not in parallel]
        graph.remove_edges_from(bridges)
        core = max(nx.connected_components(graph), key=len) if graph.number_of_nodes() else set()
        degree = sd.degree()
        # a map without a loop of roads (a small extract) falls back to any intersection, then any node
        pools = (("intersections in the bridge-free core", [n for n in core if degree[n] >= 3]),
                 ("intersections", [n for n in sd.nodes if degree[n] >= 3]), ("nodes", list(sd.nodes)))
        self.pool, ids = next(((name, ids) for name, ids in pools if ids), ("nodes", []))
        if not ids:
            raise ValueError(f"RandomGoalSampler: the SD map {sd.source!r} has no nodes to use as destinations")
        self.nodes = np.array([sd.nodes[n].xy for n in ids])
        self.min_distance = min_distance

    def __call__(self, rng, pose_map) -> np.ndarray:
        far = np.flatnonzero(np.linalg.norm(self.nodes - pose_map[:2], axis=1) >= self.min_distance)
        pick = rng.choice(far) if len(far) else rng.integers(len(self.nodes))
        return self.nodes[pick].copy()


def random_goal_sampler(scenario: Scenario, min_distance: float = 400.0) -> RandomGoalSampler:
    return RandomGoalSampler(scenario, min_distance)


def start_pose_towards(scenario: Scenario, sd_point, goal) -> tuple[np.ndarray, float]:
    """A true start pose at ``sd_point`` facing the way the shortest route to ``goal`` leaves it."""
    best = None
    for h in np.linspace(-np.pi, np.pi, 8, endpoint=False):
        try:
            r = scenario.graph.plan(np.asarray(sd_point, dtype=float), h, goal)
        except RouteError:
            continue
        if best is None or r.length < best.length:
            best = r
    if best is None:
        raise RouteError(f"no route from {np.round(sd_point, 1).tolist()} to {np.round(goal, 1).tolist()}")
    true = scenario.true_route(best.points, 1.0)
    d = true[min(5, len(true) - 1)] - true[0]
    return np.array([true[0, 0], true[0, 1], np.arctan2(d[1], d[0])]), best.length
