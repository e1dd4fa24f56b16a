"""Fixtures of the map tests: the real HD maps (loaded once) and small known HD maps
(tests/helpers/hd_maps.py builds them)."""

import numpy as np
import pytest

from src.maps.hd_map import HDLane
from tests.helpers.hd_maps import lane_from_centre, straight_lane
from tests.helpers.paths import need
from tests.helpers.real_maps import HD_FILES


@pytest.fixture(scope="session")
def hd_maps():
    """name -> HDMap of every real HD map (loaded once per session)."""
    from src.maps.hd_loader import load_hd_map

    return {p.stem: load_hd_map(need(p)) for p in HD_FILES}


@pytest.fixture
def two_lane_lanes() -> dict:
    """A straight 100 m road along x with two 3.5 m lanes in the +x direction (lane 1 right, 2 left)."""
    return {1: straight_lane(1, -3.5, 0.0, left_kind="lane_line", right_kind="road_border", left_neighbour=2),
            2: straight_lane(2, 0.0, 3.5, left_kind="road_border", right_kind="lane_line", right_neighbour=1)}


@pytest.fixture
def t_junction_lanes() -> dict:
    """One-way lanes: 1 drives east to x=0, then 10 straight on to x=20 or 11 turns right to (10, -10);
    2 continues east from x=20, 3 south from (10, -10). Known answer: one intersection {10, 11},
    three roads, each with one end at it."""
    s = np.linspace(0, 1, 11)
    arc = np.stack([10 * np.sin(s * np.pi / 2), -10 + 10 * np.cos(s * np.pi / 2)], 1)   # (0,0) -> (10,-10)
    return {
        1: lane_from_centre(1, np.stack([np.linspace(-60, 0, 7), np.zeros(7)], 1), successors=(10, 11)),
        10: lane_from_centre(10, np.stack([np.linspace(0, 20, 5), np.zeros(5)], 1), left_kind="virtual",
                             right_kind="virtual", successors=(2,), predecessors=(1,)),
        11: lane_from_centre(11, arc, left_kind="virtual", right_kind="virtual", successors=(3,), predecessors=(1,)),
        2: lane_from_centre(2, np.stack([np.linspace(20, 80, 7), np.zeros(7)], 1), predecessors=(10,)),
        3: lane_from_centre(3, np.stack([np.full(7, 10.0), np.linspace(-10, -70, 7)], 1), predecessors=(11,)),
    }


@pytest.fixture
def lane_split_lanes() -> dict:
    """Lane 1 (x -50..0) splits into side-by-side neighbours 2 (right) and 3 (left) for x 0..50:
    a lane-count transition, not an intersection."""
    x0 = np.array([-50.0, 0.0])
    x1 = np.array([0.0, 50.0])
    return {
        1: HDLane(1, left=np.stack([x0, [1.75, 1.75]], 1), right=np.stack([x0, [-1.75, -1.75]], 1),
                  left_kind="road_border", right_kind="road_border", successors=(2, 3)),
        2: HDLane(2, left=np.stack([x1, [1.75, 1.75]], 1), right=np.stack([x1, [-1.75, -1.75]], 1),
                  left_kind="lane_line", right_kind="road_border", left_neighbour=3, predecessors=(1,)),
        3: HDLane(3, left=np.stack([x1, [5.25, 5.25]], 1), right=np.stack([x1, [1.75, 1.75]], 1),
                  left_kind="road_border", right_kind="lane_line", right_neighbour=2, predecessors=(1,)),
    }
