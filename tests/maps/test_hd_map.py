"""HDMap / HDLane on small known maps: geometry, queries, validation, structure (thesis 4.3.1)."""

import numpy as np
import pytest

from src.maps.errors import MapFormatError
from src.maps.hd_map import HDLane, HDMap, polygon_centroid
from src.maps.hd_structure import assemble_hd_map
from tests.helpers.hd_maps import straight_lane


def test_lane_centerline_polygon_length():
    lane = HDLane(7, left=np.array([[0.0, 2.0], [5.0, 2.0], [10.0, 2.0]]), right=np.array([[0.0, -2.0], [10.0, -2.0]]))
    c = lane.centerline()
    assert c.shape == (3, 2)
    np.testing.assert_allclose(c, [[0, 0], [5, 0], [10, 0]], atol=1e-12)
    np.testing.assert_allclose(lane.centerline(11)[:, 0], np.arange(11.0))
    assert lane.length == pytest.approx(10.0)
    ring = lane.polygon()
    np.testing.assert_array_equal(ring[0], ring[-1])
    assert len(ring) == 6
    x, y = ring[:, 0], ring[:, 1]
    assert 0.5 * abs(np.sum(x[:-1] * y[1:] - x[1:] * y[:-1])) == pytest.approx(40.0)   # 10 m x 4 m
    np.testing.assert_allclose(polygon_centroid(ring[:-1]), [5.0, 0.0], atol=1e-12)


def test_queries_on_two_lane_road(two_lane_lanes):
    hd = assemble_hd_map(two_lane_lanes, source="two-lane")
    lo, hi = hd.bounds(1.0)
    np.testing.assert_allclose(lo, [-51, -4.5])
    np.testing.assert_allclose(hi, [51, 4.5])
    assert len(hd.lane_lines()) == 1                        # the shared line, once
    np.testing.assert_allclose(hd.lane_lines()[0][:, 1], 0.0)
    assert sorted(float(b[0, 1]) for b in hd.road_borders()) == [-3.5, 3.5]
    assert len(hd.road_polygons()) == 2 and hd.intersection_polygons() == []
    assert list(hd.lane_counts().values()) == [(2, 0)]
    seg = hd.segments[hd.sections[0].segment_ids[0]]
    assert seg.lane_ids == (1, 2)                           # right to left
    assert hd.roads[0].ends == (-1, -1)
    assert hd.routing_successors() == {1: (), 2: ()}
    assert len(hd.routing_components()) == 1                # lateral neighbours connect
    np.testing.assert_allclose(hd.road_centerline(0)[:, 1], 0.0, atol=1e-12)   # middle of the one-way segment


def test_transformed_moves_geometry(two_lane_lanes):
    hd = assemble_hd_map(two_lane_lanes)
    R = np.array([[0.0, -1.0], [1.0, 0.0]])
    moved = hd.transformed(R, np.array([10.0, 0.0]))
    np.testing.assert_allclose(moved.lanes[1].right[0], [10 + 3.5, -50.0])
    assert moved.lane_counts() == hd.lane_counts()


def test_validate_names_dangling_references(two_lane_lanes):
    from dataclasses import replace
    lanes = dict(two_lane_lanes)
    lanes[1] = replace(lanes[1], successors=(99,))
    with pytest.raises(MapFormatError, match=r"some/file\.osm: lane 1 successor 99"):
        HDMap(lanes, source="some/file.osm")
    lanes = dict(two_lane_lanes)
    lanes[2] = replace(lanes[2], right_neighbour=5)
    with pytest.raises(MapFormatError, match="lane 2 right_neighbour 5"):
        HDMap(lanes, source="f")
    with pytest.raises(MapFormatError, match="lane 1 left_kind 'paint'"):
        HDMap({1: replace(two_lane_lanes[1], left_kind="paint", left_neighbour=None)}, source="f")
    with pytest.raises(MapFormatError, match="no vehicle lanes"):
        HDMap({}, source="f")
    with pytest.raises(MapFormatError, match=r"lane 1 left boundary has shape \(1, 2\)"):
        HDMap({1: HDLane(1, left=np.zeros((1, 2)), right=np.zeros((2, 2)))}, source="f")


def test_t_junction_known_structure(t_junction_lanes):
    hd = assemble_hd_map(t_junction_lanes, source="t")
    assert len(hd.intersections) == 1
    x = hd.intersections[0]
    assert x.lane_ids == (10, 11)
    assert hd.lanes[10].in_intersection and hd.lanes[10].intersection_id == 0
    assert not hd.lanes[1].in_intersection and hd.lanes[1].road_id != -1
    assert len(hd.roads) == 3 and len(x.road_ids) == 3
    ends = {hd.lanes[k].road_id: hd.roads[hd.lanes[k].road_id].ends for k in (1, 2, 3)}
    assert ends[hd.lanes[1].road_id] == (-1, 0)
    assert ends[hd.lanes[2].road_id] == (0, -1)
    assert ends[hd.lanes[3].road_id] == (0, -1)
    # polygon = union of the two lanes: covers their centrelines, area between the lane-sum bounds
    ring = x.polygon
    area = 0.5 * abs(np.sum(ring[:-1, 0] * ring[1:, 1] - ring[1:, 0] * ring[:-1, 1]))
    a10, a11 = 20 * 3.5, (np.pi / 2 * 10) * 3.5
    assert max(a10, a11) < area < (a10 + a11) * 1.1


def test_lane_split_is_a_transition_not_an_intersection(lane_split_lanes):
    hd = assemble_hd_map(lane_split_lanes)
    assert hd.intersections == {}
    assert len(hd.roads) == 1 and len(hd.sections) == 2
    road = hd.roads[0]
    assert [hd.lane_counts()[s] for s in road.section_ids] == [(1, 0), (2, 0)]
    assert hd.segments[hd.sections[road.section_ids[1]].segment_ids[0]].lane_ids == (2, 3)


def test_opposite_neighbours_make_two_segments():
    lanes = {1: straight_lane(1, -3.5, 0.0, left_neighbour=2, left_neighbour_opposite=True),
             # lane 2 drives -x: its left boundary is y = 0, its right y = 3.5
             2: HDLane(2, left=np.array([[50.0, 0.0], [-50.0, 0.0]]), right=np.array([[50.0, 3.5], [-50.0, 3.5]]),
                       left_neighbour=1, left_neighbour_opposite=True)}
    hd = assemble_hd_map(lanes)
    assert len(hd.sections) == 1 and len(hd.sections[0].segment_ids) == 2
    assert list(hd.lane_counts().values()) == [(1, 1)]
    np.testing.assert_allclose(hd.road_centerline(0)[:, 1], 0.0, atol=1e-12)   # between the directions
