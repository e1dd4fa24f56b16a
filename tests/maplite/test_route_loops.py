"""Routes that pass the same road twice (thesis 3.3.4 planning with U-turns barred): to reach a goal
behind it the car loops round a block and comes back along the road it started on. The route's
node stations follow the passes in order, and the local planners only see the current pass."""

import numpy as np
import pytest

from src.runtime.maplite.stack import ROUTE_AHEAD_M, ROUTE_BEHIND_M, MapLiteStack, StackParams
from src.runtime.maplite.planning.road_graph import RoadGraph
from src.sim.maplite.closed_loop import Scenario, drive
from src.sim.maplite.sensors import SensorParams
from src.sim.maplite.world import WorldParams
from tests.helpers.sd_maps import make_map

# a road 0 -> 1 -> 2 east, and a block 2 -> 3 -> 4 -> 1 north of it
NODES = {0: (0.0, 0.0), 1: (100.0, 0.0), 2: (200.0, 0.0), 3: (200.0, 100.0), 4: (100.0, 100.0)}
EDGES = [(0, 1), (1, 2), (2, 3), (3, 4), (4, 1)]
START, GOAL = np.array([60.0, 0.0]), np.array([30.0, 0.0])


@pytest.fixture(scope="module")
def loop_map():
    return make_map(NODES, EDGES)


def test_node_stations_follow_the_passes(loop_map):
    r = RoadGraph(loop_map).plan(START, 0.0, GOAL)
    assert r.nodes in ([1, 2, 3, 4, 1], [1, 4, 3, 2, 1])      # round the block either way (same length)
    assert r.length == pytest.approx(40 + 400 + 70, abs=1.0)
    # node 1 is passed at 40 m and again at 440 m (the nearest route point would give both one station)
    assert r.node_s == pytest.approx([40, 140, 240, 340, 440], abs=1.0)
    assert np.all(np.diff(r.node_s) > 0)


def test_planners_get_only_the_current_pass(loop_map):
    stack = MapLiteStack(loop_map, np.array([*START, 0.0]), StackParams())
    assert stack.set_goal(GOAL)
    pts = np.random.default_rng(0).uniform(-25, 25, (1500, 2))
    stack.on_scan(0.1, pts, np.abs(pts[:, 1]) < 3)
    route = stack.replanner.route
    assert route is not None and route.nodes[0] == route.nodes[-1] == 1 and len(route.nodes) == 5
    for progress, heading in ((0.0, 1.0), (470.0, -1.0)):      # at x = 60 on the way out, then back
        stack.mission.progress = progress
        ahead = stack._route_ahead(route.points)
        s_of = np.array([route.s[np.argmin(np.linalg.norm(route.points - p, axis=1) + 1e3 * (np.abs(route.s - progress) > 200))]
                         for p in ahead])
        assert s_of.min() >= progress - ROUTE_BEHIND_M - 1.0 and s_of.max() <= progress + ROUTE_AHEAD_M + 1.0
        nearest = int(np.argmin(np.linalg.norm(ahead - [60.0, 0.0], axis=1)))
        assert np.sign((ahead[nearest + 1] - ahead[nearest])[0]) == heading


def test_drives_round_the_block_to_a_goal_behind(loop_map):
    """Closed loop: out east, round the block, back west along the start road to the goal, with no
    perceived road end on the way back (the other pass's points once flipped the goal point)."""
    scenario = Scenario(loop_map, WorldParams(max_displacement=3.0, long_wavelength=(300.0, 600.0)), seed=5)
    start = np.array([*scenario.roads.points[np.argmin(np.linalg.norm(scenario.roads.sd_points - START, axis=1))], 0.0])
    log = drive(scenario, start, [GOAL], StackParams.from_dict({"variational_every": 2}),
                sensors=SensorParams(n_points=1200), seed=6, max_time=150.0)
    s = log.summary()
    assert s["goals_reached"] == 1 and s["interventions"] == 0 and s["faults"] == 0
    assert s["km"] == pytest.approx(0.51, abs=0.05)
    assert log.counts["road_end"] < 0.02 * log.counts["scans"]      # 6 of 1018 scans (the whole route: 102 of 215, stuck)
