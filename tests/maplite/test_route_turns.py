"""Route planner turn rule (ours, on top of thesis 3.3.4): A* over directed edges with no U-turn
and no junction turn sharper than ``max_turn_deg`` anywhere on the route, the goal end included."""

import numpy as np
import pytest

from src.runtime.maplite.planning.road_graph import RoadGraph, RouteError
from tests.helpers.sd_maps import make_map

# A road east 0 -> 1 -> 2, a spur from junction 1 back up to 3 at a 162 deg turn for a car coming
# from 0, and a loop 2 -> 4 -> 5 -> 3 that reaches the spur from its other end.
NODES = {0: (0.0, 0.0), 1: (100.0, 0.0), 2: (200.0, 0.0), 3: (10.0, 30.0), 4: (200.0, 100.0), 5: (0.0, 100.0)}
EDGES = [(0, 1), (1, 2), (1, 3), (2, 4), (4, 5), (5, 3)]
SPUR = 2                                  # edge id of 1 -> 3
LOOP = 50 + 100 + 100 + 200 + np.hypot(10, 70)     # (50, 0) -> 1 -> 2 -> 4 -> 5 -> 3


@pytest.fixture
def fork_map():
    return make_map(NODES, EDGES)


def _point_on_spur(d_from_1: float) -> np.ndarray:
    u = (np.array(NODES[3]) - NODES[1]) / np.linalg.norm(np.subtract(NODES[3], NODES[1]))
    return np.array(NODES[1]) + d_from_1 * u


def test_turn_allowed_known_angles(fork_map):
    g = RoadGraph(fork_map)
    assert g.turn_allowed(1, 0, True, 1, True)             # straight on at junction 1
    assert not g.turn_allowed(1, 0, True, SPUR, True)      # 162 deg back up the spur
    assert not g.turn_allowed(1, 0, True, 0, False)        # U-turn back along the edge it came by
    assert g.turn_allowed(1, 1, False, SPUR, True)         # from 2 (heading west) into the spur: 18 deg
    assert g.turn_allowed(2, 1, True, 3, True)             # a 90 deg bend at a degree-2 node
    assert g.turn_allowed(3, 5, True, SPUR, False)         # degree 2: the road's own bend is driven
    assert RoadGraph(fork_map, max_turn_deg=180.0).turn_allowed(1, 0, True, SPUR, True)
    assert np.degrees(np.arccos(-(g.dep_v[0]) @ g.dep_u[SPUR])) == pytest.approx(161.6, abs=0.1)


def test_route_avoids_a_sharp_turn_at_an_inner_node(fork_map):
    """Goal at the far end of the spur: the node-only route turns 162 deg at node 1; the
    directed-edge search drives round the loop and arrives at 3 from 5 instead."""
    goal = np.array(NODES[3])
    sharp = RoadGraph(fork_map, max_turn_deg=180.0).plan([50.0, 0.0], 0.0, goal)
    assert sharp.nodes == [1] and sharp.length == pytest.approx(50 + np.hypot(90, 30), abs=1.0)
    r = RoadGraph(fork_map).plan([50.0, 0.0], 0.0, goal)
    # (route lengths are of the 1 m resampled polyline, which cuts each corner by a few cm)
    assert r.nodes == [1, 2, 4, 5, 3] and r.length == pytest.approx(LOOP, abs=1.0)
    assert [e for e, _ in r.edges][:5] == [0, 1, 3, 4, 5]
    heading = np.arctan2(*np.diff(r.points, axis=0)[:, ::-1].T)
    turn = np.abs((np.diff(heading) + np.pi) % (2 * np.pi) - np.pi)
    assert np.degrees(turn.max()) < 135.0


def test_goal_end_turn_obeys_the_rule(fork_map):
    """A goal 20 m up the spur from junction 1: reached from the spur's far end (node 3, driving
    back down it), not by the 162 deg turn at 1 straight after the start edge."""
    goal = _point_on_spur(20.0)
    r = RoadGraph(fork_map).plan([50.0, 0.0], 0.0, goal)
    spur_len = np.hypot(90, 30)
    assert r.length == pytest.approx(LOOP + spur_len - 20.0, abs=1.0)
    assert r.edges[-1] == (SPUR, False) and np.linalg.norm(r.points[-1] - goal) < 1e-6
    # from the other side (coming from 2, heading west) the spur is a gentle right: direct
    r = RoadGraph(fork_map).plan([150.0, 0.0], np.pi, goal)
    assert r.nodes == [1] and r.length == pytest.approx(50 + 20, abs=1.0)


def test_no_route_when_only_a_sharp_turn_leads_there():
    m = make_map({k: NODES[k] for k in (0, 1, 2, 3)}, [(0, 1), (1, 2), (1, 3)])
    with pytest.raises(RouteError, match="sharper than 135"):
        RoadGraph(m).plan([50.0, 0.0], 0.0, NODES[3])
    assert RoadGraph(m, max_turn_deg=170.0).plan([50.0, 0.0], 0.0, NODES[3]).nodes == [1]


def test_turn_rule_parameters_are_checked(fork_map):
    for bad in ({"max_turn_deg": 0.0}, {"max_turn_deg": 200.0}, {"turn_span": 0.0}):
        with pytest.raises(ValueError, match="max_turn_deg|turn_span"):
            RoadGraph(fork_map, **bad)
