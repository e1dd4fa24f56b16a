"""The real HD maps (hd_maps/ in the real data folder) load through the Lanelet2 / CommonRoad readers (thesis 4.3.1).

Expected numbers were read off the files (lanelet counts, the Anglet <intersection> element) and
checked against renders of the geometry: Karlsruhe has a four-arm signalised crossing, two
roundabouts and T-junctions in four disconnected areas; Anglet one 4-way crossing; A9 a motorway
with an exit and an entry ramp (no junction area: the ramps split off lane edges); Starnberg six
junctions of urban two-way roads.
"""

import xml.etree.ElementTree as ET

import numpy as np
import pytest

from src.maps.hd_map import HDMap
from src.geometry.utm import lonlat_to_utm
from tests.helpers.paths import need
from tests.helpers.real_maps import ANGLET, KARLSRUHE, STARNBERG

# name: (vehicle lanes, roads, sections, intersections with lanes, lane-less junctions, routing components)
EXPECTED = {
    "lanelet2_karlsruhe_mapping_example": (388, 63, 161, 14, 7, [146, 143, 89, 8, 1, 1]),
    "FRA_Anglet-1_1_T-1": (20, 4, 4, 1, 0, [20]),
    "DEU_A9-3_1_T-1": (32, 5, 8, 0, 2, [32]),
    "DEU_Starnberg-1_1_T-1": (91, 15, 22, 6, 0, [91]),
}


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_every_real_map_loads_with_its_structure(hd_maps, name):
    hd = hd_maps[name]
    lanes, roads, sections, xs, junctions, comps = EXPECTED[name]
    assert isinstance(hd, HDMap) and hd.name == name
    assert len(hd.lanes) == lanes
    assert len(hd.roads) == roads and len(hd.sections) == sections
    with_lanes = [x for x in hd.intersections.values() if x.lane_ids]
    assert len(with_lanes) == xs and len(hd.intersections) - len(with_lanes) == junctions
    assert [len(c) for c in hd.routing_components()] == comps
    # every lane is either in one intersection or in exactly one road / section / segment
    for ln in hd.lanes.values():
        if ln.in_intersection:
            assert ln.intersection_id in hd.intersections and ln.road_id == -1
            assert ln.id in hd.intersections[ln.intersection_id].lane_ids
        else:
            assert ln.intersection_id == -1
            assert ln.id in hd.segments[ln.segment_id].lane_ids
            assert hd.segments[ln.segment_id].section_id == ln.section_id
            assert hd.sections[ln.section_id].road_id == ln.road_id
    # every routing reference resolves and is mirrored
    for ln in hd.lanes.values():
        for s in ln.successors:
            assert ln.id in hd.lanes[s].predecessors
        for p in ln.predecessors:
            assert ln.id in hd.lanes[p].successors
    # every junction meets >= 3 road ends (an HD lane cluster may also hold slip lanes of one road)
    for x in hd.intersections.values():
        ends = sum(r.ends.count(x.id) for r in hd.roads.values())
        assert ends >= 3 or x.lane_ids
        assert np.array_equal(x.polygon[0], x.polygon[-1]) and len(x.polygon) >= 4


def test_karlsruhe_vehicle_lanelets_and_boundaries(hd_maps):
    """371 lanelets in the file; 328 pass German vehicle rules (road/highway, not the 17 shared
    bicycle/pedestrian paths, bicycle lanes, crosswalks, walkways, rails); 60 are two-way."""
    import lanelet2
    from lanelet2.io import Origin
    from lanelet2.projection import UtmProjector

    lmap = lanelet2.io.load(str(need(KARLSRUHE)), UtmProjector(Origin(49.0, 8.4)))
    assert len(lmap.laneletLayer) == 371
    hd = hd_maps["lanelet2_karlsruhe_mapping_example"]
    assert len({abs(k) for k in hd.lanes}) == 328
    twins = [ln for ln in hd.lanes.values() if ln.twin is not None]
    assert len(twins) == 120
    for ln in twins:
        other = hd.lanes[ln.twin]
        np.testing.assert_allclose(other.left, ln.right[::-1])
        np.testing.assert_allclose(other.right, ln.left[::-1])
    assert {ln.subtype for ln in hd.lanes.values()} == {"road", "highway"}
    kinds = {k for ln in hd.lanes.values() for k in (ln.left_kind, ln.right_kind)}
    assert kinds == {"lane_line", "road_border", "virtual"}
    assert len(hd.lane_lines()) == 100 and len(hd.road_borders()) == 307
    # neighbours share the boundary geometry
    for ln in hd.lanes.values():
        if ln.left_neighbour is not None:
            nb = hd.lanes[ln.left_neighbour]
            shared = nb.left[::-1] if ln.left_neighbour_opposite else nb.right
            np.testing.assert_allclose(shared, ln.left)


def test_karlsruhe_frame_is_utm_minus_first_node(hd_maps):
    hd = hd_maps["lanelet2_karlsruhe_mapping_example"]
    assert hd.epsg == 32632
    root = ET.parse(str(need(KARLSRUHE))).getroot()
    nodes = root.findall("node")
    lat0, lon0 = float(nodes[0].get("lat")), float(nodes[0].get("lon"))
    e, n, _ = lonlat_to_utm(lon0, lat0, 32632)
    np.testing.assert_allclose(hd.origin, [float(e), float(n)], atol=1e-6)
    # a boundary point of a known lanelet lands where pyproj puts its node
    ways = {w.get("id"): w for w in root.findall("way")}
    rel = next(r for r in root.findall("relation") if r.get("id") == "42440")
    left_way = next(m.get("ref") for m in rel.findall("member") if m.get("role") == "left")
    first = ways[left_way].find("nd").get("ref")
    node = next(x for x in nodes if x.get("id") == first)
    e1, n1, _ = lonlat_to_utm(float(node.get("lon")), float(node.get("lat")), 32632)
    ln = hd.lanes[42440] if 42440 in hd.lanes else hd.lanes[-42440]
    pts = np.concatenate([ln.left, ln.right])
    assert np.min(np.linalg.norm(pts - (np.array([float(e1), float(n1)]) - hd.origin), axis=1)) < 0.01


def test_anglet_intersection_matches_the_file(hd_maps):
    hd = hd_maps["FRA_Anglet-1_1_T-1"]
    root = ET.parse(str(need(ANGLET))).getroot()
    (x_el,) = root.findall("intersection")
    inside = {int(s.get("ref")) for inc in x_el.findall("incoming") for s in inc
              if s.tag.startswith("successors")}
    (x,) = hd.intersections.values()
    assert set(x.lane_ids) == inside and len(inside) == 12
    assert len(x.road_ids) == 4
    for r in hd.roads.values():
        assert sorted(r.ends) == [-1, x.id]
    assert list(hd.lane_counts().values()) == [(1, 1)] * 4
    # geo-reference from the location point
    assert hd.epsg == 32630
    e, n, _ = lonlat_to_utm(-1.51921, 43.48921, 32630)
    np.testing.assert_allclose(hd.origin, [float(e), float(n)])


def test_commonroad_placeholder_and_missing_georeference(hd_maps):
    for name in ("DEU_Starnberg-1_1_T-1", "DEU_A9-3_1_T-1"):
        hd = hd_maps[name]
        assert hd.epsg == 0 and np.array_equal(hd.origin, [0.0, 0.0])
    # coordinates stay as in the file
    root = ET.parse(str(need(STARNBERG))).getroot()
    el = root.find("lanelet")
    x0 = float(el.find("leftBound/point/x").text)
    y0 = float(el.find("leftBound/point/y").text)
    np.testing.assert_allclose(hd_maps["DEU_Starnberg-1_1_T-1"].lanes[int(el.get("id"))].left[0], [x0, y0])


def test_a9_motorway_sections(hd_maps):
    hd = hd_maps["DEU_A9-3_1_T-1"]
    counts = sorted(hd.lane_counts().values())
    assert counts == [(1, 0), (2, 0), (4, 0), (4, 0), (5, 0), (5, 0), (5, 0), (6, 0)]   # one carriageway
    main = max(hd.roads.values(), key=lambda r: len(r.section_ids))
    assert all(len(hd.sections[s].segment_ids) == 1 for s in main.section_ids)
    ends = [x for r in hd.roads.values() for x in r.ends]
    assert ends.count(-1) == 4        # main road start and end, exit ramp end, entry ramp start


def test_commonroad_boundary_kinds_follow_markings_and_neighbours(hd_maps):
    hd = hd_maps["DEU_Starnberg-1_1_T-1"]      # all bounds 'no_marking': shared ones read as painted
    for ln in hd.lanes.values():
        assert ln.left_kind == ("lane_line" if ln.left_neighbour is not None else "road_border")
        assert ln.right_kind == ("lane_line" if ln.right_neighbour is not None else "road_border")
    assert len(hd.lane_lines()) > 0


def test_commonroad_literal_reading_keeps_unmarked_boundaries_virtual():
    from src.maps.commonroad_reader import read_commonroad

    hd = read_commonroad(need(STARNBERG), unmarked_shared_boundary="virtual")
    for ln in hd.lanes.values():
        assert ln.left_kind == ("virtual" if ln.left_neighbour is not None else "road_border")
        assert ln.right_kind == ("virtual" if ln.right_neighbour is not None else "road_border")
    assert hd.lane_lines() == []
    with pytest.raises(ValueError, match="unmarked_shared_boundary"):
        read_commonroad(need(STARNBERG), unmarked_shared_boundary="paint")


def test_commonroad_geotransformation_is_applied(tmp_path):
    """A scenario with a proj-string geo-reference: file x, y + translation are UTM 32N metres."""
    from src.maps.commonroad_reader import read_commonroad

    tx, ty = 500000.0, 5400000.0
    lane = """<lanelet id="1"><leftBound><point><x>0</x><y>2</y></point><point><x>10</x><y>2</y></point></leftBound>
      <rightBound><point><x>0</x><y>-2</y></point><point><x>10</x><y>-2</y></point></rightBound></lanelet>"""
    xml = f"""<?xml version='1.0'?><commonRoad commonRoadVersion="2020a"><location><geoNameId>1</geoNameId>
      <gpsLatitude>48.7</gpsLatitude><gpsLongitude>9.0</gpsLongitude><geoTransformation>
      <geoReferenceSurface>+proj=utm +zone=32 +ellps=WGS84 +datum=WGS84 +units=m +no_defs</geoReferenceSurface>
      <xTranslation>{tx}</xTranslation><yTranslation>{ty}</yTranslation></geoTransformation></location>
      {lane}</commonRoad>"""
    path = tmp_path / "geo.xml"
    path.write_text(xml)
    hd = read_commonroad(path)
    assert hd.epsg == 32632
    np.testing.assert_allclose(hd.origin, [tx, ty], atol=1e-6)
    np.testing.assert_allclose(hd.lanes[1].left, [[0, 2], [10, 2]], atol=1e-6)


def test_lanelet2_given_origin_moves_the_frame(hd_maps):
    from src.maps.lanelet2_reader import read_lanelet2

    base = hd_maps["lanelet2_karlsruhe_mapping_example"]
    moved = read_lanelet2(need(KARLSRUHE), origin_latlon=(49.0, 8.42))
    e, n, _ = lonlat_to_utm(8.42, 49.0, 32632)
    np.testing.assert_allclose(moved.origin, [float(e), float(n)])
    k = next(iter(base.lanes))
    # same UTM position either way: local + origin agree to millimetres
    np.testing.assert_allclose(moved.lanes[k].left + moved.origin, base.lanes[k].left + base.origin, atol=1e-3)
    assert len(moved.lanes) == len(base.lanes) and len(moved.intersections) == len(base.intersections)


def test_package_exports():
    from src import maps
    from src.maps.hd_loader import load_hd_map
    from src.maps.hd_raster import rasterize_labels

    assert maps.load_hd_map is load_hd_map and maps.rasterize_labels is rasterize_labels
    from src.maps import commonroad_reader
    assert len(commonroad_reader.load_hd_map(need(KARLSRUHE)).lanes) == 388   # dispatches by content
    for name in maps.__all__:
        assert getattr(maps, name) is not None
