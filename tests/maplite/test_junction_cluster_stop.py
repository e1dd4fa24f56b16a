"""Where the car stops for a goal in a junction (ours, on the mission of thesis 3.3.4): ``junction_stop``
before the junction, and before the first of its nodes when OSM splits one junction into several close
nodes."""

import dataclasses

import numpy as np
import pytest

from src.runtime.maplite.stack import MapLiteStack, StackParams
from tests.helpers.sd_maps import make_map


def _stack(gap_m: float) -> MapLiteStack:
    """A road east with two junctions ``gap_m`` apart (nodes 1 and 2), each with a side road."""
    x2 = 100.0 + gap_m
    m = make_map({0: (0.0, 0.0), 1: (100.0, 0.0), 2: (x2, 0.0), 3: (x2 + 150.0, 0.0), 4: (100.0, 100.0),
                  5: (x2, -100.0)}, [(0, 1), (1, 2), (2, 3), (1, 4), (2, 5)])
    for n in (1, 2):
        m.nodes[n] = dataclasses.replace(m.nodes[n], kind="intersection")
    return MapLiteStack(m, np.array([20.0, 0.0, 0.0]), StackParams())


@pytest.mark.parametrize("gap_m, goal_node, expected", [
    (12.0, 2, 12.0 + 8.0),     # one junction split into two nodes: stop 8 m before its first node
    (40.0, 2, 8.0),            # two junctions: 8 m before the goal's own node
    (12.0, 1, 8.0),            # goal at the first node: nothing before it to walk back over
])
def test_stop_before_the_junction_cluster(gap_m, goal_node, expected):
    stack = _stack(gap_m)
    goal = stack.map.nodes[goal_node].xy
    route = stack.graph.plan(np.array([20.0, 0.0]), 0.0, goal)
    assert stack._junction_stop(route) == pytest.approx(expected, abs=0.5)


def test_no_stop_offset_mid_edge_and_never_beyond_the_start():
    stack = _stack(12.0)
    assert stack._junction_stop(stack.graph.plan(np.array([20.0, 0.0]), 0.0, np.array([60.0, 0.0]))) == 0.0
    short = stack.graph.plan(np.array([95.0, 0.0]), 0.0, stack.map.nodes[2].xy)     # 17 m of route
    assert stack._junction_stop(short) == pytest.approx(short.length)
