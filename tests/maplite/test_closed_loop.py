"""MapLite closed loop (thesis 3.4) on a small synthetic network; faults degrade, never raise (ARCHITECTURE.md)."""

import dataclasses

import numpy as np
import pytest

from src.geometry.se2 import to_frame
from src.runtime.maplite.stack import MapLiteStack, StackParams
from src.runtime.maplite.planning.mission import STOPPED, WAIT_GOAL
from src.sim.maplite.closed_loop import Scenario, SimParams, drive, start_pose_towards
from src.sim.maplite.latency import ComputeLatency, DelayedPipeline
from src.sim.maplite.sensors import SensorParams
from src.sim.maplite.world import WorldParams
from tests.helpers.sd_maps import make_map

FAST = dict(variational_every=2)


@pytest.fixture(scope="module")
def scenario():
    # a 300 x 200 m block with a cross street, plus a detached road (unreachable goal)
    nodes = {0: (0, 0), 1: (150, 0), 2: (300, 0), 3: (300, 200), 4: (150, 200), 5: (0, 200),
             6: (800, 0), 7: (900, 0)}
    edges = [(0, 1), (1, 2), (2, 3), (3, 4), (4, 5), (5, 0), (1, 4), (6, 7)]
    m = make_map(nodes, edges)
    world = WorldParams(max_displacement=6.0, long_wavelength=(300.0, 600.0))
    return Scenario(m, world, seed=3)


def test_drives_to_goal_without_interventions_and_registration_beats_odometry(scenario):
    goal = np.array([90.0, 0.0])                                  # 70 m down the first road
    start, length = start_pose_towards(scenario, np.array([20.0, 0.0]), goal)
    log = drive(scenario, start, [goal], StackParams.from_dict(FAST), sensors=SensorParams(n_points=1200),
                seed=4, max_time=30.0)
    s = log.summary()
    assert s["goals_reached"] == 1 and s["interventions"] == 0 and s["faults"] == 0
    assert s["km"] == pytest.approx(length / 1000, abs=0.01)
    assert s["rmse_after_mean"] < s["rmse_before_mean"]            # GPS start error removed by registration
    assert log.counts["registration_ok"] > 0.9 * log.counts["scans"]


def test_unreachable_and_off_graph_goals_stop_safely(scenario):
    start, _ = start_pose_towards(scenario, np.array([20.0, 0.0]), np.array([150.0, 100.0]))
    stack = MapLiteStack(scenario.map, start, StackParams(), distance_map=scenario.dmap, graph=scenario.graph)
    assert not stack.set_goal([150.0, 600.0])                      # 400 m off the graph: rejected
    assert stack.mission.state == WAIT_GOAL
    assert stack.set_goal([850.0, 0.0])                            # on the detached road
    pts = np.random.default_rng(0).uniform(-20, 20, (800, 2))
    stack.on_scan(0.1, pts, np.abs(pts[:, 1]) < 3)
    assert stack.mission.state == STOPPED and stack.status["route"].startswith("no_route")
    steer, accel = stack.control(0.15, 0.0, 0.0, 0.05)
    assert accel <= 0.0 and stack.v_cmd == 0.0 and not stack.faults


def test_empty_offroad_scans_dropouts_and_bad_input_degrade(scenario):
    start, _ = start_pose_towards(scenario, np.array([20.0, 0.0]), np.array([150.0, 100.0]))
    p = StackParams.from_dict({"degraded_speed": 2.0})
    stack = MapLiteStack(scenario.map, start, p, distance_map=scenario.dmap, graph=scenario.graph)
    assert stack.set_goal([150.0, 100.0])
    rng = np.random.default_rng(1)
    t = 0.0
    for k in range(20):                                             # drive a little with good scans
        t += 0.1
        stack.on_wheel_speed(t, 5.0)
        stack.on_imu(t, 0.0)
        pts = rng.uniform(-25, 25, (1500, 2))
        stack.on_scan(t, pts, np.abs(pts[:, 1]) < 3)
        stack.control(t, 5.0, 0.0, 0.1)
    stack.on_scan(t + 0.1, np.zeros((0, 2)), np.zeros(0, bool))    # empty scan
    assert stack.status["registration"] == "no_road_points"
    pts = rng.uniform(-25, 25, (1500, 2))
    stack.on_scan(t + 0.2, pts, np.zeros(1500, bool))              # all off-road: we left the road
    assert stack.off_road or stack.path_odom is not None
    stack.control(t + 0.25, 5.0, 0.0, 0.05)
    assert stack.v_cmd <= 2.0 + 1e-9
    # odometry dropout: no wheel speed for 2 s -> slow down, no exception
    stack.on_scan(t + 0.3, pts, np.abs(pts[:, 1]) < 3)
    stack.control(t + 2.5, 5.0, 0.0, 0.05)
    assert stack.v_cmd <= 2.0 + 1e-9 and stack.counts["dropout_ticks"] >= 1
    # garbage never raises out of the loop
    stack.on_scan(t + 2.6, np.full((10, 3), np.nan), np.ones(7, bool))
    stack.control(t + 2.65, float("nan"), 0.0, 0.05)
    assert stack.faults and "scan" in stack.faults[0]
    with pytest.raises(ValueError, match=r"configs/maplite/stack.yaml: unknown keys \['lookahed'\]"):
        StackParams.from_dict({"lookahed": 8.0})
    with pytest.raises(ValueError, match=r"stack.yaml.var: unknown keys \['goal_rnage'\]"):
        StackParams.from_dict({"var": {"goal_rnage": 20.0}})


def test_dropout_window_in_closed_loop(scenario):
    goal = np.array([300.0, 100.0])
    start, _ = start_pose_towards(scenario, np.array([40.0, 0.0]), goal)
    sim = SimParams(dropouts=((4.0, 6.0),))
    log = drive(scenario, start, [goal], StackParams.from_dict(FAST), sim=sim, sensors=SensorParams(n_points=1000),
                seed=2, max_time=8.0)
    assert log.counts["dropout_ticks"] > 0 and not log.faults and not log.interventions


def _delivery_times(scenario, smart: bool):
    """Tick at 100 Hz, scan at 10 Hz from t = 0.1 s through the simulator's latency model
    (src/sim/maplite/latency.py); times at which a new path reaches the controller."""
    start, _ = start_pose_towards(scenario, np.array([20.0, 0.0]), np.array([150.0, 100.0]))
    # variational_every=1: every scan makes a new path (2, the default, keeps every other one)
    stack = MapLiteStack(scenario.map, start, StackParams(smart_replanning=smart, variational_every=1),
                         distance_map=scenario.dmap, graph=scenario.graph)
    pipe = DelayedPipeline(stack, ComputeLatency(perception=0.03, fast_update=0.0, full_replan=0.1))
    assert stack.set_goal([150.0, 100.0])
    rng = np.random.default_rng(0)
    times, last = [], None
    for k in range(1, 121):
        t = k / 100
        stack.on_wheel_speed(t, 0.0)
        stack.on_imu(t, 0.0)
        if k % 10 == 0:
            pts = rng.uniform(-25, 25, (600, 2))
            pipe.on_scan(t, pts, np.abs(pts[:, 1]) < 3)
            if k == 10:
                assert stack.path_odom is None          # computed, but not delivered yet
        pipe.control(t, 0.0, 0.0, 0.01)
        if stack.path_odom is not None and stack.path_odom is not last:
            times.append(t)
            last = stack.path_odom
    return np.array(times), stack, pipe


def test_latency_model_delays_paths_and_skips_scans_when_the_planner_is_slow(scenario):
    # A* on every scan: 100 + 30 ms per scan > the 100 ms scan period -> a path every 130 ms
    times, stack, pipe = _delivery_times(scenario, smart=False)
    assert times[0] == pytest.approx(0.1 + 0.13, abs=0.011)
    assert np.allclose(np.diff(times), 0.13, atol=0.011)
    assert pipe.scans_skipped >= 1 and stack.replanner.stats["astar"] == len(times) + 1
    # fast_update: only the first plan pays for A*, then every scan's path comes 30 ms after it
    times, stack, pipe = _delivery_times(scenario, smart=True)
    assert times[0] == pytest.approx(0.23, abs=0.011)
    lag = times[2:] - np.round(times[2:] - 0.03, 1)
    assert np.allclose(lag, 0.03, atol=0.011) and pipe.scans_skipped == 0
    assert stack.replanner.stats["astar"] == 1 and len(times) == 12 - 1


def test_zero_latency_passes_scans_straight_to_the_stack(scenario):
    """All latencies zero (the default): the path of a scan is there when on_scan returns."""
    start, _ = start_pose_towards(scenario, np.array([20.0, 0.0]), np.array([150.0, 100.0]))
    stack = MapLiteStack(scenario.map, start, StackParams(), distance_map=scenario.dmap, graph=scenario.graph)
    pipe = DelayedPipeline(stack, SimParams().latency())
    assert stack.set_goal([150.0, 100.0]) and not pipe.latency.modelled
    pts = np.random.default_rng(0).uniform(-25, 25, (600, 2))
    pipe.on_scan(0.1, pts, np.abs(pts[:, 1]) < 3)
    assert stack.path_odom is not None and stack.counts["scans"] == 1 and not pipe.pending


def test_perceived_road_ending_ahead_stops_the_car(scenario):
    """A dead end 7 m ahead while the route goes on: no tail beyond the plan, stop before the end."""
    start, _ = start_pose_towards(scenario, np.array([20.0, 0.0]), np.array([150.0, 100.0]))
    stack = MapLiteStack(scenario.map, start, StackParams(registration=False), distance_map=scenario.dmap,
                         graph=scenario.graph)
    assert stack.set_goal([150.0, 100.0])
    rng = np.random.default_rng(3)
    for k in range(1, 4):
        t = 0.1 * k
        stack.on_wheel_speed(t, 3.0)
        stack.on_imu(t, 0.0)
        pts = rng.uniform(-25, 25, (1500, 2))
        stack.on_scan(t, pts, (np.abs(pts[:, 1]) < 3) & (pts[:, 0] < 7.0 - 0.3 * k))
        stack.control(t, 3.0, 0.0, 0.05)
    assert stack.counts["road_end"] >= 1 and stack.stop_odom is not None
    local = to_frame(stack.ekf.pose, stack.path_odom)
    assert local[:, 0].max() < 8.0                                    # the path ends at the road's end
    ahead = float(to_frame(stack.ekf.pose, stack.stop_odom[None])[0, 0]) - stack.p.road_end_margin
    assert stack.v_cmd <= np.sqrt(2 * stack.p.speed.a_decel * max(ahead, 0.0)) + 1e-9 and not stack.faults


def test_random_destinations_are_intersections_and_a_car_that_cannot_go_on_ends_its_run(scenario):
    from src.sim.maplite.closed_loop import RandomGoalSampler
    sampler = RandomGoalSampler(scenario, min_distance=200.0)
    rng = np.random.default_rng(0)
    goals = {tuple(sampler(rng, np.array([0.0, 0.0, 0.0]))) for _ in range(50)}
    assert goals == {(150.0, 200.0)}                     # node 4: the only intersection >= 200 m away
    # none far enough: any intersection, never a corner (degree 2) or the detached road's ends
    assert {tuple(sampler(rng, np.array([150.0, 100.0, 0.0]))) for _ in range(50)} == {(150.0, 0.0), (150.0, 200.0)}
    # every destination on the detached road: each one fails where the car stands, and the run ends
    # after max_failed_goals of them instead of sampling goals forever
    start, _ = start_pose_towards(scenario, np.array([20.0, 0.0]), np.array([90.0, 0.0]))
    log = drive(scenario, start, [np.array([850.0, 0.0])], StackParams.from_dict(FAST),
                sim=SimParams(max_failed_goals=4, stuck_timeout=1.0), sensors=SensorParams(n_points=600),
                seed=1, min_km=5.0, goal_sampler=lambda r, pose: np.array([850.0, 0.0]), max_time=600.0)
    assert log.aborted.startswith("stuck at") and log.goals_failed == 4 and log.goals_reached == 0
    assert log.t[-1] < 60.0 and not log.faults


def test_intervention_puts_the_car_back_on_its_route(scenario):
    route = scenario.graph.plan(np.array([20.0, 0.0]), 0.0, np.array([150.0, 150.0]))   # east, then north at x=150
    true = scenario.true_route(route.points, 1.0)
    k = len(true) // 4                                              # on the first, eastbound road
    off = true[k] + np.array([0.0, 4.0])
    pose = scenario.route_pose(off, route.points)
    assert np.min(np.linalg.norm(true - pose[:2], axis=1)) < 1e-9   # a point of the true route ...
    assert np.linalg.norm(pose[:2] - off) <= 4.0 + 1e-9             # ... the nearest one
    step = true[k + 1] - true[k - 1]
    assert abs(np.angle(np.exp(1j * (pose[2] - np.arctan2(step[1], step[0]))))) < 0.2   # facing along it
    assert scenario.route_pose(off + np.array([0.0, 60.0]), route.points) is None     # too far from the route


def test_random_destinations_skip_junctions_beyond_a_bridge():
    from src.sim.maplite.closed_loop import RandomGoalSampler
    # a 200 m block (0-1-2-3) with a spur from corner 1 out to a T junction (4: 5, 6) beyond a bridge
    nodes = {0: (0, 0), 1: (200, 0), 2: (200, 200), 3: (0, 200), 4: (400, 0), 5: (400, 50), 6: (400, -50),
             7: (100, 0), 8: (100, 200)}
    edges = [(0, 7), (7, 1), (1, 2), (2, 8), (8, 3), (3, 0), (7, 8), (1, 4), (4, 5), (4, 6)]
    sc = Scenario(make_map(nodes, edges), WorldParams(max_displacement=2.0), seed=0)
    sampler = RandomGoalSampler(sc, min_distance=0.0)
    rng = np.random.default_rng(0)
    goals = {tuple(sampler(rng, np.array([0.0, 0.0, 0.0]))) for _ in range(60)}
    assert goals == {(100.0, 0.0), (100.0, 200.0), (200.0, 0.0)}   # never the T junction 4 beyond bridge 1-4
    assert sampler.pool == "intersections in the bridge-free core"
    # a map with no loop of roads (a small extract): any intersection instead
    tree = Scenario(make_map({0: (0, 0), 1: (100, 0), 2: (200, 0), 3: (100, 100)}, [(0, 1), (1, 2), (1, 3)]),
                    WorldParams(max_displacement=2.0), seed=0)
    fallback = RandomGoalSampler(tree, min_distance=0.0)
    assert fallback.pool == "intersections" and tuple(fallback(rng, np.zeros(3))) == (100.0, 0.0)


def test_goal_in_a_junction_is_stopped_before_it_and_the_next_turn_starts_from_there(scenario):
    """A goal at intersection node 1: the car stops junction_stop (8 m) before it, not inside the
    junction, then turns left into the cross street for the next goal without leaving the road."""
    stack_stops = []
    orig = MapLiteStack._junction_stop

    def spy(self, route):
        out = orig(self, route)
        stack_stops.append(out)
        return out

    nodes = dict(scenario.map.nodes)
    MapLiteStack._junction_stop = spy
    try:
        for n in (1, 4):                            # the degree-3 nodes (make_map marks all 'joint')
            scenario.map.nodes[n] = dataclasses.replace(nodes[n], kind="intersection")
        start = np.array([*(np.array([90.0, 0.0]) + scenario.roads.field(np.array([[90.0, 0.0]]))[0]), 0.0])
        log = drive(scenario, start, [np.array([150.0, 0.0]), np.array([150.0, 90.0])],
                    params=StackParams(**FAST), sim=SimParams(goal_timeout=60.0), seed=5, max_time=80.0)
    finally:
        MapLiteStack._junction_stop = orig
        scenario.map.nodes.update(nodes)
    assert log.goals_reached == 2 and log.goals_failed == 0 and not log.interventions
    assert stack_stops[0] == 8.0 and stack_stops[-1] == 0.0     # goal 1 in a junction, goal 2 mid-edge
    # where it stopped for goal 1: about 8 m short of node 1 along the road (map-frame x ~ 142)
    T = np.array(log.true_xy)
    t = np.array(log.t)
    sd_x = T[:, 0] - scenario.roads.field(T)[:, 0]
    first_stop = np.flatnonzero((np.linalg.norm(np.diff(T, axis=0), axis=1) < 1e-3) & (sd_x[1:] > 100))[0]
    assert 138.0 < sd_x[first_stop] < 147.5 and t[first_stop] < 30.0
