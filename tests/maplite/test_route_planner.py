"""Route planning (thesis 3.3.4): A* known answers, Algorithm 1 fast replanning, faults; mission FSM."""

import numpy as np
import pytest

from src.runtime.maplite.planning.mission import (
    ARRIVED,
    DRIVE,
    INTERSECTION,
    STOPPED,
    WAIT_GOAL,
    MissionFSM,
    manoeuvre,
)
from src.geometry.polyline import distance_to_polyline
from src.runtime.maplite.planning.replanner import FastReplanner, fast_update
from src.runtime.maplite.planning.road_graph import RoadGraph, RouteError
from tests.helpers.networkx_reference import networkx_astar_length
from tests.helpers.sd_maps import make_map


def test_astar_known_answer_and_matches_networkx(grid_map):
    g = RoadGraph(grid_map)
    nodes, cost = g.astar({0: 0.0}, {8: 0.0})
    assert cost == pytest.approx(400.0) and nodes[0] == 0 and nodes[-1] == 8 and len(nodes) == 5
    for a, b in [(0, 8), (2, 6), (1, 7), (3, 5)]:
        assert g.astar({a: 0.0}, {b: 0.0})[1] == pytest.approx(networkx_astar_length(g, a, b))


def test_plan_from_mid_edge_pose_respects_heading(grid_map):
    g = RoadGraph(grid_map)
    # on edge 0-1 at x = 30 heading east, goal at node 6 (0, 200): must continue east, then come back
    r = g.plan([30.0, 0.0], 0.0, [0.0, 200.0])
    assert r.length == pytest.approx(70 + 200 + 100, abs=1e-6)     # 1 -> 4 -> 7 -> 6
    # heading west: straight back to node 0 then north
    r = g.plan([30.0, 0.0], np.pi, [0.0, 200.0])
    assert r.length == pytest.approx(30 + 200, abs=1e-6)
    assert np.max(np.linalg.norm(np.diff(r.points, axis=0), axis=1)) <= 1.0 + 1e-9   # dense waypoints
    assert r.nodes == [0, 3, 6]


def test_no_u_turn_at_the_first_node(grid_map):
    """A car 3 m before node 1 heading east (stopped at a goal there) must not plan back along
    the edge it came by: a goal behind it on that edge or at node 0 is reached round the block."""
    g = RoadGraph(grid_map)
    r = g.plan([97.0, 0.0], 0.0, [50.0, 0.0])            # behind, same edge: 1 -> 4 -> 3 -> 0 -> x = 50
    assert r.length == pytest.approx(3 + 300 + 50, abs=1e-6) and r.nodes == [1, 4, 3, 0]
    r = g.plan([97.0, 0.0], 0.0, [0.0, 0.0])             # node 0 behind: round the block, not 3 + 100
    assert r.length == pytest.approx(3 + 300, abs=1e-6)
    r = g.plan([97.0, 0.0], 0.0, [200.0, 0.0])           # ahead: unchanged
    assert r.length == pytest.approx(103.0, abs=1e-6) and r.nodes == [1]
    # a dead end at the first node leaves no route that the car can drive: RouteError, not a U-turn
    m = make_map({0: (0.0, 0.0), 1: (100.0, 0.0)}, [(0, 1)])
    with pytest.raises(RouteError, match="unreachable"):
        RoadGraph(m).plan([90.0, 0.0], 0.0, [20.0, 0.0])


def test_oneway_is_respected():
    m = make_map({0: (0, 0), 1: (100, 0), 2: (100, 100), 3: (0, 100)}, [(0, 1), (1, 2), (2, 3), (3, 0)], oneway={0})
    g = RoadGraph(m)
    nodes, cost = g.astar({1: 0.0}, {0: 0.0})        # 1 -> 0 is against the one-way: go round
    assert cost == pytest.approx(300.0) and nodes == [1, 2, 3, 0]


def test_goal_off_graph_and_unreachable():
    m = make_map({0: (0, 0), 1: (100, 0), 2: (500, 0), 3: (600, 0)}, [(0, 1), (2, 3)])
    g = RoadGraph(m)
    with pytest.raises(RouteError, match="from the road graph"):
        g.plan([10.0, 0.0], 0.0, [50.0, 300.0])
    with pytest.raises(RouteError, match="unreachable"):
        g.plan([10.0, 0.0], 0.0, [550.0, 0.0])
    rp = FastReplanner(g)
    path, status = rp.step([550.0, 0.0], np.array([10.0, 0.0, 0.0]), np.zeros(3))
    assert path is None and status.startswith("no_route")


def test_algorithm1_fast_update_and_deviation_replan(grid_map):
    rp = FastReplanner(RoadGraph(grid_map), recalculate_threshold=8.0)
    goal = np.array([200.0, 200.0])
    path, status = rp.step(goal, np.array([10.0, 0.0, 0.0]), np.zeros(3))
    assert status == "planned" and rp.stats["astar"] == 1
    # the registration moved the map by (2, -1): the path moves with it, no A*
    T = np.array([2.0, -1.0, 0.0])
    path2, status = rp.step(goal, np.array([20.0, 1.0, 0.0]), T)
    assert status == "fast_update" and rp.stats["astar"] == 1
    assert np.allclose(path2, rp.route.points + [2.0, -1.0])
    assert np.allclose(fast_update(rp.route, T), path2)
    # the vehicle is 20 m off the route: A* again
    _, status = rp.step(goal, np.array([50.0, 20.0, 0.0]), T)
    assert status == "replanned" and rp.stats["astar"] == 2
    # the 'no smart replanning' ablation runs A* every time
    dumb = FastReplanner(RoadGraph(grid_map), smart=False)
    for _ in range(3):
        dumb.step(goal, np.array([10.0, 0.0, 0.0]), np.zeros(3))
    assert dumb.stats["astar"] == 3
    assert distance_to_polyline(np.array([50.0, 5.0]), np.array([[0.0, 0.0], [100.0, 0.0]])) == pytest.approx(5.0)


def test_mission_fsm_sequence(grid_map):
    g = RoadGraph(grid_map)
    route = g.plan([10.0, 0.0], 0.0, [200.0, 50.0])       # east to node 2, then north (the only shortest route)
    fsm = MissionFSM()
    assert fsm.update(route, [10.0, 0.0, 0.0], 0.0) == WAIT_GOAL
    fsm.set_goal([200.0, 50.0])
    inter = {1, 2, 5}
    states = []
    for s in np.arange(0, route.length + 1, 2.0):
        xy = np.array([np.interp(s, route.s, route.points[:, 0]), np.interp(s, route.s, route.points[:, 1])])
        states.append(fsm.update(route, xy, 5.0, inter))
    assert DRIVE in states and INTERSECTION in states
    assert route.nodes == [1, 2] and [n for n, _ in fsm.traversals] == [1, 2]
    assert dict(fsm.traversals)[2] == "left" and dict(fsm.traversals)[1] == "straight"
    assert fsm.update(route, route.points[-1], 0.0, inter) == ARRIVED
    # a goal in a junction: stop_offset before the route's end is where the car stops and arrives
    fsm3 = MissionFSM()
    fsm3.set_goal([200.0, 50.0])
    fsm3.stop_offset = 8.0
    assert fsm3.stop_point(route) == pytest.approx([200.0, 42.0])
    stop = fsm3.stop_point(route)
    fsm3.progress = route.length - 20.0          # driven most of the way (progress is searched near the last)
    assert fsm3.update(route, stop, 0.0, inter) == ARRIVED and fsm3.remaining(route) == pytest.approx(0.0, abs=1e-6)
    fsm3.set_goal([200.0, 50.0])
    assert fsm3.stop_offset == 0.0
    fsm2 = MissionFSM()
    fsm2.set_goal([0.0, 0.0])
    fsm2.fail("no_route")
    assert fsm2.state == STOPPED and fsm2.update(None, [0, 0, 0], 0.0) == STOPPED
    assert manoeuvre(route, route.node_s[list(route.nodes).index(2)]) == "left"


def test_route_records_the_edge_under_each_point(grid_map):
    g = RoadGraph(grid_map)
    r = g.plan([10.0, 0.0], 0.0, [200.0, 150.0])                # east on 0-1, 1-2, north on 2-5, 5-8
    assert len(r.point_edge) == len(r.points) and r.point_fwd.all()
    changes = r.point_edge[np.r_[True, np.diff(r.point_edge) != 0]].tolist()
    assert changes == [e for e, _ in r.edges] and len(changes) == 4
    assert r.point_edge[np.searchsorted(r.s, 50.0)] == r.edges[0][0]     # x = 60 lies on edge 0-1


def test_full_replan_starts_on_the_route_edge_not_a_side_road(grid_map):
    """Just past intersection 1 with a registration that puts the car 5 m left and 0.3 rad off:
    projecting afresh snaps onto the side road 1-4 (a 345 m detour: 4, 5, 2, back to x = 150); the full replan instead starts
    from the route's own edge at the vehicle's progress (49 m to the goal)."""
    g = RoadGraph(grid_map)
    goal = np.array([150.0, 0.0])
    noisy = np.array([101.0, 5.0, 0.3])
    assert g.plan(noisy[:2], noisy[2], goal).length == pytest.approx(345.0)   # the old rule: 4, 5, 2, back
    rp = FastReplanner(g, smart=False)
    rp.step(goal, np.array([60.0, 0.0, 0.0]), np.zeros(3))
    _, status = rp.step(goal, noisy, np.zeros(3))
    assert status == "planned" and rp.stats["astar"] == 2 and rp.stats["start_on_route"] == 1
    assert rp.route.length == pytest.approx(49.0, abs=1e-6) and rp.route.edges[0][1]
    # facing back along the route or farther than the threshold from it: projected afresh
    rp2 = FastReplanner(g, smart=False)
    rp2.step(goal, np.array([60.0, 0.0, 0.0]), np.zeros(3))
    assert rp2.start_edge(np.array([101.0, 5.0, np.pi])) is None
    assert rp2.start_edge(np.array([101.0, 20.0, 0.0])) is None
    assert rp2.start_edge(np.array([70.0, 2.0, 0.1])) == (rp2.route.edges[0][0], True)


def test_mission_counts_no_traversal_far_off_the_route_or_twice(grid_map):
    g = RoadGraph(grid_map)
    route = g.plan([10.0, 0.0], 0.0, [200.0, 50.0])
    fsm = MissionFSM()
    fsm.set_goal([200.0, 50.0])
    for x in np.arange(10.0, 170.0, 2.0):                      # 20 m beside the route: not on it
        fsm.update(route, [x, 20.0, 0.0], 5.0, {1, 2, 5})
    assert fsm.traversals == []
    fsm.set_goal([200.0, 50.0])
    for x in np.arange(10.0, 130.0, 2.0):
        fsm.update(route, [x, 0.0, 0.0], 5.0, {1, 2, 5})
    fsm.new_route()                                            # replanned from behind node 1
    for x in np.arange(90.0, 130.0, 2.0):
        fsm.update(route, [x, 0.0, 0.0], 5.0, {1, 2, 5})
    assert [n for n, _ in fsm.traversals] == [1]
