"""The MapLite navigation stack (thesis 3.3, Fig. 3-2; control of 3.4.1, 5.5).

Per sensor message:
- wheel speed, IMU yaw rate -> local EKF (5.4.3): the smooth odometry frame everything is driven in;
- labelled lidar scan -> topometric registration (3.3.3) with the odometry increment since the last
  scan -> vehicle pose in the SD map frame x_t -> map->odometry transform T = o_t (+) x_t^-1 ->
  route planner (3.3.4, Algorithm 1) -> mission FSM -> variational planner (3.3.5) on the scan with
  the route as reference -> a local path stored in the odometry frame;
- control tick -> pure pursuit on the stored path (d = 8 m, 3.4.1), dynamic speed controller (3.4.1)
  capped by the speed law (5.5.2), PID loops for the steering rate and acceleration (3.4.1).

Ablations of 3.4.4 are switches: ``registration`` (off: the map stays where GPS put it at start and
moves with odometry only), ``variational`` (off: pure pursuit follows the route itself),
``smart_replanning`` (off: A* on every map update).

Mission: the FSM's INTERSECTION sub-task caps the speed for left/right turns (``turn_speed``);
stopped within ``goal_radius`` of the goal ends the mission (no replan around the block); a goal
at an intersection node is stopped at ``junction_stop`` before the node, or before the first node
of its junction when OSM splits one junction into several close nodes (out of the junction, so the
next route's first turn has room).

Compute latency is not modelled here: on the car a scan's path reaches the controller when
planning returns. The simulator delays it by an emulated compute time (src/sim/maplite/latency.py,
the 'no smart replanning' ablation of 3.4.4) through ``take_scan`` / ``plan_scan``, the two halves
of ``on_scan``.

A registration that re-anchors along the road ('reanchored': a jump of up to 20 m when a junction
comes into view, see src.runtime.maplite.localization.registration) counts as registered; the route progress follows it.
Faults degrade, never raise: no route -> stop; registration diverged or scan without road ->
coast on odometry (counted) and slow to ``degraded_speed``; wheel-speed dropout longer than
``odom_timeout`` -> the EKF coasts and the car slows down; the vehicle's own cell off the segmented
road -> slow down; the perceived road ending ahead (the goal point within ``road_end_distance``
and short of the reference: a dead end the misplaced map leads into) -> stop before its end, counted;
any exception inside a step -> stop command, recorded in ``faults``.

Invalid sensor values (ours; ARCHITECTURE.md "Errors and safety"): a wheel speed or yaw rate the
EKF refuses as invalid (non-finite, beyond its physical bounds such as a 1e4 m/s glitch, a bad or
jumped stamp) is a missing message, so ``last_wheel_t`` and the dropout logic see it; one it gates
as an outlier still arrived (braking outruns the model's acceleration for a few readings). The
EKF's health (src.runtime.ekf) is acted on at every tick: 'degraded' slows to ``degraded_speed``,
'lost' stops. Stop statuses say why (``status['stop']``, the mission's reason): 'localization_lost:
...' (the EKF is lost, or the registered pose is off the road graph or not finite: the car does not
know where it is) is not 'no_route: ...' (the goal is off the graph or unreachable). Non-finite
control inputs are replaced (speed by the EKF's, steering by the last command); a non-finite
command is a full brake.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from src.maps.sd_map import SDMap
from src.runtime.ekf import make_local_ekf
from src.runtime.maplite.localization.road_distance_map import RoadDistanceMap
from src.geometry.se2 import between, compose, inverse, to_frame, transform_points
from src.runtime.maplite.localization.registration import (
    RegistrationParams,
    TopometricRegistration,
)
from src.runtime.maplite.planning.mission import ARRIVED, STOPPED, WAIT_GOAL, MissionFSM
from src.runtime.control.pid import PID
from src.runtime.control.pure_pursuit import PurePursuit
from src.runtime.maplite.planning.replanner import FastReplanner
from src.runtime.maplite.planning.road_graph import RoadGraph
from src.runtime.control.speed_control import DynamicSpeedController, SpeedLimits, speed_law
from src.runtime.maplite.planning.variational_planner import VariationalParams, VariationalPlanner
from src.utils.config import from_mapping

ROUTE_BEHIND_M = 10.0   # ours: route handed to the local planners, behind the car ...
ROUTE_AHEAD_M = 100.0   # ... and ahead of it (> speed-control horizon 40 m + goal range 22 m)


@dataclass
class StackParams:
    """The stack's tunables; configs/maplite/stack.yaml holds the same values and documents each."""

    wheelbase: float = 2.7             # Prius wheelbase (ours)
    lookahead: float = 8.0             # 3.4.1 pure pursuit d = 8 m (at speed)
    min_lookahead: float = 4.0         # ours: lookahead at low speed (turns at junctions) ...
    lookahead_time: float = 1.0        # ours: ... d(v) = clip(lookahead_time v, min_lookahead, lookahead); 0 = fixed d
    max_steer: float = 0.55            # ours: Prius-like steering limit (rad)
    alpha: float = 0.1                 # 5.5.2 alpha
    recalculate_threshold: float = 8.0 # 3.3.4 Algorithm 1 recalculate_threshold (ours: value not given)
    goal_tolerance: float = 30.0       # ours: goal farther than this from the graph is rejected
    start_tolerance: float = 50.0      # ours: a registered pose farther than this from the graph is a lost localization
    max_turn_deg: float = 135.0        # ours: no junction turn sharper than this on a route (road_graph)
    degraded_speed: float = 3.0        # ours: speed cap while coasting on odometry
    turn_speed: float = 3.5            # ours: speed cap for a left/right turn at an intersection (FSM sub-task)
    junction_stop: float = 8.0         # ours: a goal at an intersection node: stop this far before it (= lookahead)
    junction_cluster_gap: float = 25.0 # ours: ... before the first of its junction's nodes on the route, each this close to the next
    odom_timeout: float = 0.5          # ours: wheel-speed silence that counts as a dropout (s)
    diverged_slow_after: int = 5       # ours: consecutive failed registrations before slowing
    road_end_distance: float = 8.0     # ours: goal point nearer than this (= lookahead) and ...
    road_end_gap: float = 5.0          # ours: ... farther than this from r_n: the road ends, stop ...
    road_end_margin: float = 3.0       # ours: ... this far before the goal point (it lies on the road's edge)
    steer_pid: tuple = (8.0, 0.0, 0.1) # 3.4.1 steering PID gains -> steering rate (ours)
    speed_pid: tuple = (1.5, 0.3, 0.0) # 3.4.1 speed PID gains -> acceleration (ours)
    max_steer_rate: float = 0.8        # ours (rad/s)
    max_accel: float = 1.5             # ours
    max_brake: float = 4.0             # ours
    registration: bool = True          # 3.4.4 ablation 1 off
    variational: bool = True           # 3.4.4 ablation 2 off
    smart_replanning: bool = True      # 3.4.4 ablation 4 off
    variational_every: int = 2         # ours: run the variational planner on every n-th scan (5 Hz)
    wheel_speed_var: float = 0.0025    # ours: EKF measurement variances, (0.05 m/s)^2 ...
    yaw_rate_var: float = 0.0001       # ours: ... and (0.01 rad/s)^2
    speed: SpeedLimits = field(default_factory=SpeedLimits)
    reg: RegistrationParams = field(default_factory=RegistrationParams)
    var: VariationalParams = field(default_factory=VariationalParams)

    @classmethod
    def from_dict(cls, d: dict | None) -> StackParams:
        """From a mapping with the keys of configs/maplite/stack.yaml (unknown keys: ConfigError)."""
        return from_mapping(cls, d, "configs/maplite/stack.yaml")


class MapLiteStack:
    def __init__(self, sd_map: SDMap, initial_pose_map, params: StackParams | None = None, t0: float = 0.0,
                 distance_map: RoadDistanceMap | None = None, graph: RoadGraph | None = None, seed: int = 0):
        self.p = params or StackParams()
        self.map = sd_map
        self.dmap = distance_map or RoadDistanceMap(sd_map, cell=0.5)
        if graph is None or graph.max_turn_deg != self.p.max_turn_deg:
            graph = RoadGraph(sd_map, max_turn_deg=self.p.max_turn_deg)
        self.graph = graph
        self.ekf = make_local_ekf(t0=t0)
        self.registration = TopometricRegistration(self.dmap, initial_pose_map, self.p.reg, seed=seed)
        self.replanner = FastReplanner(self.graph, self.p.recalculate_threshold, self.p.goal_tolerance,
                                       smart=self.p.smart_replanning, start_tolerance=self.p.start_tolerance)
        self.mission = MissionFSM()
        self._junctions = np.array([v.xy for v in sd_map.nodes.values() if v.kind == "intersection"]).reshape(-1, 2)
        self._junction_ids = {n for n, v in sd_map.nodes.items() if v.kind == "intersection"}
        self.variational = VariationalPlanner(self.p.var)
        self.pursuit = PurePursuit(self.p.wheelbase, self.p.lookahead, self.p.max_steer,
                                   self.p.min_lookahead, self.p.lookahead_time)
        self.speed = DynamicSpeedController(self.p.speed, self.pursuit)
        self.steer_pid = PID(*self.p.steer_pid, u_min=-self.p.max_steer_rate, u_max=self.p.max_steer_rate)
        self.speed_pid = PID(*self.p.speed_pid, u_min=-self.p.max_brake, u_max=self.p.max_accel)
        self.path_odom: np.ndarray | None = None     # what pure pursuit follows, odometry frame
        self.route_odom: np.ndarray | None = None
        self.stop_odom: np.ndarray | None = None     # where the perceived road ends (odometry frame)
        self.last_scan_odom = self.ekf.pose
        self.last_wheel_t = t0
        self.t = t0
        self.failed_registrations = 0
        self.off_road = False
        self._planned = False
        self.delta_cmd = 0.0
        self.v_cmd = 0.0
        self.status: dict = {}
        self.faults: list[str] = []
        self.counts = {"scans": 0, "registration_ok": 0, "registration_coast": 0, "variational_none": 0,
                       "no_route": 0, "dropout_ticks": 0, "road_end": 0, "localization_lost": 0,
                       "invalid_wheel_speed": 0, "invalid_imu": 0, "bad_control_input": 0}

    # ---- mission -------------------------------------------------------------------------
    def set_goal(self, goal_map) -> bool:
        """Accept a goal (map frame). Rejected (False, mission stays waiting) if off the road graph
        or not a finite (x, y)."""
        goal = np.asarray(goal_map, dtype=float).reshape(-1) if np.size(goal_map) else np.zeros(0)
        if goal.shape != (2,) or not np.all(np.isfinite(goal)):
            self.status["goal"] = f"rejected: {goal.tolist()} is not a finite map-frame (x, y)"
            return False
        goal_map = goal
        proj = self.graph.project(goal)
        if not proj.distance <= self.p.goal_tolerance:
            self.status["goal"] = f"rejected: {proj.distance:.1f} m from the road graph"
            return False
        self.replanner.reset()
        self.mission.set_goal(goal_map)
        self.status["goal"] = "accepted"
        return True

    # ---- odometry --------------------------------------------------------------------------
    def on_wheel_speed(self, t: float, v: float) -> bool:
        """A wheel speed into the EKF; True when accepted. An invalid one (module docstring) is missing."""
        ok = self.ekf.update_wheel_speed(t, v, self.p.wheel_speed_var)
        if ok or self.ekf.last_result in ("gated", "too_late"):
            self.last_wheel_t = max(self.last_wheel_t, float(t))   # a valid message arrived: not a dropout
        else:
            self.counts["invalid_wheel_speed"] += 1
        return ok

    def on_imu(self, t: float, yaw_rate: float) -> bool:
        ok = self.ekf.update_imu(t, yaw_rate, self.p.yaw_rate_var)
        if not ok and self.ekf.last_result not in ("gated", "too_late"):
            self.counts["invalid_imu"] += 1
        return ok

    @property
    def odom_pose(self) -> np.ndarray:
        return self.ekf.pose

    def map_pose(self) -> np.ndarray:
        """Vehicle pose in the SD map frame now: the last registered pose moved by odometry since."""
        return compose(self.registration.pose, between(self.last_scan_odom, self.ekf.pose))

    # ---- perception + planning (one labelled scan) ----------------------------------------
    def on_scan(self, t: float, points, labels) -> None:
        """A labelled scan: registration, route and local planning at once (``take_scan`` then ``plan_scan``)."""
        try:
            self.plan_scan(*self.take_scan(t, points, labels))
        except Exception as exc:  # noqa: BLE001 - never out of the control loop: stop and record
            self.scan_fault(t, exc)

    def take_scan(self, t: float, points, labels) -> tuple:
        """Receive a scan: counted, the odometry advanced to its time. Returns the job
        (t, odometry pose at t, points (N, 2), labels (N,)) that ``plan_scan`` processes."""
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        labels = np.asarray(labels, dtype=bool).reshape(-1)
        if len(points) != len(labels):
            raise ValueError(f"scan: {len(points)} points but {len(labels)} labels")
        finite = np.all(np.isfinite(points), axis=1)
        points, labels = points[finite], labels[finite]
        self.counts["scans"] += 1
        self.ekf.predict_to(t)
        return t, self.ekf.pose, points, labels

    def scan_fault(self, t: float, exc: Exception) -> None:
        """An exception while handling the scan at ``t``: recorded, no path (the controller stops)."""
        self.faults.append(f"t={t:.2f} scan: {type(exc).__name__}: {exc}")
        self.path_odom = None

    def localization_lost(self, reason: str) -> None:
        """The car does not know where it is: no path (the controller brakes), the mission stops, and says why."""
        status = f"localization_lost: {reason}"
        self.counts["localization_lost"] += 1
        self.status["stop"] = status
        self.mission.fail(status)
        self.route_odom = self.path_odom = None

    def plan_scan(self, t, odom, points, labels) -> None:
        """Plan on a received scan (a ``take_scan`` job); sets ``path_odom``, the path the controller follows."""
        health = self.ekf.health_at(t)
        self.status["localization"] = str(health)
        if health.lost:
            self.last_scan_odom = odom
            self.localization_lost(f"odometry EKF: {health.reason}")
            return
        delta = between(self.last_scan_odom, odom)
        if self.p.registration:
            res = self.registration.update(delta, points, labels)
            ok = res.status in ("ok", "recovered", "reanchored")
            self.status["registration"] = res.status
        else:
            self.registration.predict(delta)
            ok = True
            self.status["registration"] = "disabled"
        self.last_scan_odom = odom
        self.counts["registration_ok" if ok else "registration_coast"] += 1
        self.failed_registrations = 0 if ok else self.failed_registrations + 1
        pose_map = self.registration.pose
        if not np.all(np.isfinite(pose_map)):
            self.localization_lost(f"registered pose {np.asarray(pose_map).tolist()} is not finite")
            return
        T = compose(odom, inverse(pose_map))
        if self.mission.goal is None or self.mission.state in (WAIT_GOAL, ARRIVED):
            self.path_odom = None
            return
        route = self.replanner.route
        remaining = self.mission.remaining(route)
        # within goal_radius of the goal's point on the road (the route's end): stop here. Without
        # this a full replan after a small overshoot would send the car round the block.
        at_goal = route is not None and np.linalg.norm(pose_map[:2] - self.mission.stop_point(route)) < self.mission.goal_radius
        if at_goal or (remaining is not None and remaining < self.mission.goal_radius):
            if abs(self.ekf.x[3]) < self.mission.stopped_speed:
                self.mission.state = ARRIVED   # stopped at the goal: no replan around the block
            if at_goal or abs(self.ekf.x[3]) < self.mission.stopped_speed:
                self.path_odom = None          # no path: the controller brakes to a stop
                return
        route_odom, status = self.replanner.step(self.mission.goal, pose_map, T)
        self.status["route"] = status
        if status in ("planned", "replanned"):
            self.mission.new_route()
            self.mission.stop_offset = self._junction_stop(self.replanner.route)
        if route_odom is None:
            if self.replanner.failure in ("start_off_graph", "invalid_input"):
                self.localization_lost(status)      # the pose, not the goal, is wrong
                return
            self.counts["no_route"] += 1
            self.status["stop"] = status
            self.mission.fail(status)
            self.route_odom = self.path_odom = None
            return
        self.status.pop("stop", None)
        self.route_odom = route_odom
        self.mission.update(self.replanner.route, pose_map, float(self.ekf.x[3]), self._junction_ids)
        self.off_road = bool(len(points)) and not self._own_cell_is_road(points, labels)
        route_ahead = self._route_ahead(route_odom)
        ref_vehicle = to_frame(odom, route_ahead)
        plan = None
        if self.p.variational and self.path_odom is not None and self._planned and \
                self.counts["scans"] % max(self.p.variational_every, 1):
            return          # keep the last local plan (it lives in the odometry frame)
        self._planned = False
        if self.p.variational:
            plan = self.variational.plan(points, labels, ref_vehicle)
            if plan is None:
                self.counts["variational_none"] += 1
        self.stop_odom = None
        if plan is not None and self._road_ends(plan, ref_vehicle):
            self.counts["road_end"] += 1
            self.path_odom = transform_points(odom, plan.path)       # no tail: stop at the road's end
            self.stop_odom = transform_points(odom, plan.goal[None])[0]
            self._planned = True
        elif plan is not None:
            # continue along the route beyond the local goal, shifted to start at it, so the
            # lookahead never runs out and the path has no step where plan and route meet
            j = int(np.argmin(np.linalg.norm(ref_vehicle - plan.goal, axis=1)))
            tail = ref_vehicle[j + 1:] + (plan.goal - ref_vehicle[j])
            local = np.vstack([plan.path, tail]) if len(tail) else plan.path
            self.path_odom = transform_points(odom, local)
            self._planned = True
        else:
            self.path_odom = route_ahead

    def _route_ahead(self, route_odom: np.ndarray) -> np.ndarray:
        """The route from ``ROUTE_BEHIND_M`` behind the vehicle's progress to ``ROUTE_AHEAD_M`` past it.

        The local planners and pure pursuit start from the route point nearest the car. A route that
        passes the same road twice (it loops round a block to head back, U-turns being barred) would
        hand them the other pass, heading the wrong way, about half the time: the goal point then
        flips behind the car, which weaves at full lock and stops at a 'road end' every few metres."""
        s = self.replanner.route.s
        progress = self.mission.progress
        keep = (s >= progress - ROUTE_BEHIND_M) & (s <= progress + ROUTE_AHEAD_M)
        return route_odom[keep] if keep.sum() >= 2 else route_odom[-2:]

    def _junction_stop(self, route) -> float:
        """How far before the route's end the car stops: 0, or, when the route ends at an
        intersection node, ``junction_stop`` before the junction it belongs to (at most the route's
        length). A junction that OSM splits into several nodes (a dual carriageway's crossing, a
        small triangle) is one junction: its nodes on the route, each within ``junction_cluster_gap``
        of the next, are walked back from the goal and the car stops before the first. Why: stopped
        between them, the next route starts with two turns within 10-20 m from standstill, which
        swept the car off the road or left it at a perceived road end until the goals timed out."""
        if route is None or not len(self._junctions) or len(route.points) < 2:
            return 0.0
        if np.min(np.linalg.norm(self._junctions - route.points[-1], axis=1)) > 1.0:
            return 0.0
        entry = route.length
        for node, s in zip(reversed(route.nodes), reversed(list(route.node_s))):
            if node not in self._junction_ids or entry - s > self.p.junction_cluster_gap:
                break
            entry = float(s)
        return float(min(route.length - entry + self.p.junction_stop, route.length))

    def _road_ends(self, plan, ref_vehicle) -> bool:
        """The goal point is close although the reference goes on: no perceived road ahead."""
        if np.linalg.norm(plan.goal) >= self.p.road_end_distance:
            return False
        r = np.linalg.norm(ref_vehicle, axis=1)
        ahead = ref_vehicle[int(np.argmin(r)):]
        r_n = ahead[min(int(np.searchsorted(np.cumsum(np.linalg.norm(np.diff(ahead, axis=0), axis=1)),
                                            self.p.var.goal_range)), len(ahead) - 1)]
        return bool(np.linalg.norm(r_n - plan.goal) > self.p.road_end_gap)

    def _own_cell_is_road(self, points, labels, radius: float = 2.0) -> bool:
        near = np.linalg.norm(points, axis=1) < radius + 3.0
        if near.sum() < 5:
            return True
        return bool(labels[near].mean() > 0.3)

    # ---- control tick ----------------------------------------------------------------------
    def control(self, t: float, v_meas: float, steer_meas: float, dt: float) -> tuple[float, float]:
        """(steering rate, acceleration) for the actuators. Stops on any fault; never raises, and
        the command is always finite."""
        try:
            if not np.isfinite(t):
                raise ValueError(f"control tick at non-finite time {t!r}")
            v_ok, s_ok, dt_ok = (np.isfinite(v) for v in (v_meas, steer_meas, dt))
            if not (v_ok and s_ok and dt_ok and dt > 0):
                self.counts["bad_control_input"] += 1
            if not v_ok:
                v_meas = float(self.ekf.x[3])              # the odometry's speed instead of a broken reading
            if not s_ok:
                steer_meas = self.delta_cmd
            if not (dt_ok and dt > 0):
                dt = 0.0                                    # the PID loops hold their last output
            steer_rate, accel = self._control(t, float(v_meas), float(steer_meas), float(dt))
            if not (np.isfinite(steer_rate) and np.isfinite(accel)):
                raise ValueError(f"non-finite command ({steer_rate}, {accel})")
            return steer_rate, accel
        except Exception as exc:  # noqa: BLE001 - never out of the control loop
            return self.control_fault(t, exc)

    def control_fault(self, t: float, exc: Exception) -> tuple[float, float]:
        """An exception in the control tick at ``t``: recorded; the command is a full brake."""
        self.faults.append(f"t={t!r} control: {type(exc).__name__}: {exc}")
        self.status["stop"] = f"fault: {type(exc).__name__}: {exc}"
        return 0.0, -self.p.max_brake

    def _control(self, t, v_meas, steer_meas, dt):
        self.ekf.predict_to(t)
        self.t = t
        state = self.mission.state
        path = self.path_odom
        health = self.ekf.health_at(t)
        self.status["localization"] = str(health)
        if health.lost:
            self.status["stop"] = f"localization_lost: odometry EKF: {health.reason}"
            self.delta_cmd, self.v_cmd = self.delta_cmd, 0.0
        elif path is None or state in (WAIT_GOAL, ARRIVED, STOPPED) or len(path) < 2:
            self.delta_cmd, self.v_cmd = self.delta_cmd, 0.0
        else:
            local = to_frame(self.ekf.pose, path)
            self.pursuit.set_speed(max(v_meas, 0.0))
            delta = self.pursuit.command(local)
            if delta is None:
                self.v_cmd = 0.0
            else:
                self.delta_cmd = delta
                remaining = self.mission.remaining(self.replanner.route)
                if self.stop_odom is not None:
                    ahead = float(to_frame(self.ekf.pose, self.stop_odom[None])[0, 0]) - self.p.road_end_margin
                    remaining = ahead if remaining is None else min(remaining, ahead)
                v = self.speed.command(local, max(v_meas, 0.0), dt, s_stop=remaining)
                v = min(v, speed_law(delta, self.p.speed.v_max, self.p.alpha))
                degraded = (t - self.last_wheel_t > self.p.odom_timeout or health.state != "ok"
                            or self.failed_registrations >= self.p.diverged_slow_after or self.off_road)
                if t - self.last_wheel_t > self.p.odom_timeout:
                    self.counts["dropout_ticks"] += 1
                if degraded:
                    v = min(v, self.p.degraded_speed)
                if state == "INTERSECTION" and self.mission.current_manoeuvre in ("left", "right"):
                    v = min(v, self.p.turn_speed)
                self.v_cmd = v
        steer_rate = self.steer_pid.step(self.delta_cmd, steer_meas, dt)
        accel = self.speed_pid.step(self.v_cmd, v_meas, dt)
        if self.v_cmd == 0.0 and v_meas < 0.5:
            accel = -self.p.max_brake if v_meas > 0.05 else min(accel, 0.0)
        return steer_rate, accel
