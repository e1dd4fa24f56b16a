"""Fault cases of MapLite's planners (src/runtime/maplite/planning/, thesis 3.3.4-3.3.5, and the
controllers of src/runtime/control/, 3.4.1): NaN / inf start poses, headings, goals and transforms,
a start far off the road graph, unreachable goals, bad graph parameters, NaN references for the
variational planner and NaN paths for pure pursuit and the speed controller.

``RoadGraph.plan`` refuses with a ``RouteError`` that names what is wrong (its ``kind``);
``FastReplanner.step`` turns it into a status and never returns a NaN path as 'planned'; the
local planners and controllers return "no plan" / a finite command."""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from tests.faults.harness import Case

C = "planner"
NAN, INF = float("nan"), float("inf")


@lru_cache(maxsize=1)
def graph():
    from src.runtime.maplite.planning.road_graph import RoadGraph
    from tests.helpers.sd_maps import make_map

    nodes = {0: (0, 0), 1: (150, 0), 2: (300, 0), 3: (300, 200), 4: (150, 200), 5: (0, 200),
             6: (800, 0), 7: (900, 0)}
    edges = [(0, 1), (1, 2), (2, 3), (3, 4), (4, 5), (5, 0), (1, 4), (6, 7)]
    return RoadGraph(make_map(nodes, edges))


def _plan(start=(20.0, 0.0), heading=0.0, goal=(250.0, 0.0), **kw):
    def run(tmp):
        return graph().plan(np.asarray(start, dtype=float), heading, np.asarray(goal, dtype=float), **kw)
    return run


def _step(goal=(250.0, 0.0), pose=(20.0, 0.0, 0.0), T=(0.0, 0.0, 0.0), warm=False):
    def run(tmp):
        from src.runtime.maplite.planning.replanner import FastReplanner

        rp = FastReplanner(graph())
        if warm:
            path, status = rp.step(np.array([250.0, 0.0]), np.array([20.0, 0.0, 0.0]), np.zeros(3))
            assert status == "planned"
        path, status = rp.step(np.asarray(goal, dtype=float), np.asarray(pose, dtype=float), np.asarray(T, dtype=float))
        return rp, path, status
    return run


def _refused(prefix, keeps_route=None):
    def check(res):
        rp, path, status = res
        assert path is None and status.startswith(prefix), f"path {None if path is None else path[:2]}, status {status!r}"
        if keeps_route is not None:
            assert (rp.route is not None) == keeps_route
        return True
    return check


def _graph_params(**kw):
    def run(tmp):
        from src.runtime.maplite.planning.road_graph import RoadGraph

        return RoadGraph(graph().map, **kw)
    return run


def _variational(reference=None, points=None):
    def run(tmp):
        from src.runtime.maplite.planning.variational_planner import VariationalPlanner

        rng = np.random.default_rng(0)
        pts = rng.uniform(-25, 25, (800, 2)) if points is None else points
        lab = np.abs(pts[:, 1]) < 3.0
        ref = np.stack([np.linspace(-10, 40, 51), np.zeros(51)], axis=1) if reference is None else reference
        return VariationalPlanner().plan(pts, lab, ref)
    return run


def _plan_ok_or_none(plan) -> bool:
    if plan is None:
        return True
    assert np.all(np.isfinite(plan.path)) and np.all(np.isfinite(plan.goal)), "non-finite plan"
    return True


def _pursuit(path):
    def run(tmp):
        from src.runtime.control.pure_pursuit import PurePursuit

        return PurePursuit().command(np.asarray(path, dtype=float))
    return run


def _speed(path, v_now=5.0, dt=0.05, s_stop=None):
    def run(tmp):
        from src.runtime.control.pure_pursuit import PurePursuit
        from src.runtime.control.speed_control import DynamicSpeedController, SpeedLimits

        ctl = DynamicSpeedController(SpeedLimits(), PurePursuit())
        return ctl.command(np.asarray(path, dtype=float), v_now, dt, s_stop)
    return run


def _mission_nan_pose(tmp):
    from src.runtime.maplite.planning.mission import MissionFSM

    route = graph().plan(np.array([20.0, 0.0]), 0.0, np.array([250.0, 0.0]))
    fsm = MissionFSM()
    fsm.set_goal([250.0, 0.0])
    fsm.update(route, np.array([30.0, 0.0, 0.0]), 5.0)
    p = fsm.progress
    state = fsm.update(route, np.array([NAN, NAN, 0.0]), 5.0)
    return fsm, state, p


STRAIGHT = np.stack([np.linspace(0, 40, 41), np.zeros(41)], axis=1)


def cases() -> list[Case]:
    def err(name, run, mentions, finding=""):
        return Case(C, name, run, expect="error", mentions=mentions, finding=finding, timeout_s=5)

    def safe(name, run, check, finding=""):
        return Case(C, name, run, expect="safe", check=check, finding=finding, timeout_s=5)

    F_HEAD = "A NaN start heading plans the start edge backwards."
    F_FAR = "A start 1,400 km off the graph is planned silently."
    F_T = "A NaN transform gives an all-NaN path with status `planned`."
    return [
        err("nan_start_heading", _plan(heading=NAN), ("heading", "finite"), F_HEAD),
        err("inf_start_heading", _plan(heading=INF), ("heading", "finite"), F_HEAD),
        err("nan_start_point", _plan(start=(NAN, 0.0)), ("start", "finite"), F_HEAD),
        err("start_1400km_off_graph", _plan(start=(1.4e6, 0.0)), ("start", "start_tolerance", "not on this map"), F_FAR),
        err("start_60m_off_graph", _plan(start=(75.0, 60.0)), ("start", "start_tolerance"), F_FAR),
        err("nan_goal", _plan(goal=(NAN, NAN)), ("goal", "finite"), "`set_goal([nan, nan])` returns True"),
        err("goal_off_graph", _plan(goal=(150.0, 600.0)), ("goal", "goal_tolerance")),
        err("goal_unreachable", _plan(goal=(850.0, 0.0)), ("unreachable",)),
        err("start_edge_not_in_graph", _plan(start_edge=(999, True)), ("edge 999",)),
        safe("replanner_nan_transform", _step(T=(NAN, NAN, NAN)), _refused("invalid_pose", keeps_route=False), F_T),
        safe("replanner_nan_transform_keeps_route", _step(T=(0.0, NAN, 0.0), warm=True),
             _refused("invalid_pose", keeps_route=True), F_T),
        safe("replanner_nan_pose", _step(pose=(NAN, NAN, NAN)), _refused("invalid_pose"), F_T),
        safe("replanner_nan_heading", _step(pose=(20.0, 0.0, NAN)), _refused("invalid_pose"), F_HEAD),
        safe("replanner_nan_goal", _step(goal=(NAN, NAN)), _refused("invalid_pose")),
        safe("replanner_start_far_off_is_off_graph", _step(pose=(1.4e6, 0.0, 0.0)), _refused("off_graph"), F_FAR),
        safe("replanner_unreachable_is_no_route", _step(goal=(850.0, 0.0)), _refused("no_route")),
        safe("replanner_pose_jumps_off_graph_after_route", _step(pose=(1.4e6, 0.0, 0.0), warm=True),
             _refused("off_graph", keeps_route=False), F_FAR),
        err("graph_nan_max_turn", _graph_params(max_turn_deg=NAN), ("RoadGraph", "max_turn_deg")),
        err("graph_zero_waypoint_step", _graph_params(waypoint_step=0.0), ("RoadGraph", "waypoint_step")),
        safe("variational_nan_reference", _variational(reference=np.full((10, 2), NAN)), lambda p: p is None),
        safe("variational_nan_points", _variational(points=np.full((500, 2), NAN)), lambda p: p is None),
        safe("variational_some_nan_points", _variational(points=np.where(
            np.arange(1600).reshape(800, 2) % 7 == 0, NAN, np.random.default_rng(1).uniform(-25, 25, (800, 2)))),
             _plan_ok_or_none),
        safe("pure_pursuit_nan_path", _pursuit(np.full((10, 2), NAN)), lambda d: d is None or np.isfinite(d)),
        safe("speed_nan_path", _speed(np.full((10, 2), NAN)), lambda v: v == 0.0),
        safe("speed_nan_measured_speed", _speed(STRAIGHT, v_now=NAN), lambda v: np.isfinite(v) and v >= 0),
        safe("speed_nan_stop_distance", _speed(STRAIGHT, s_stop=NAN), lambda v: v == 0.0),
        safe("mission_nan_pose_keeps_progress", _mission_nan_pose,
             lambda r: np.isfinite(r[0].progress) and r[0].progress == r[2] and r[1] == "DRIVE"),
    ]
