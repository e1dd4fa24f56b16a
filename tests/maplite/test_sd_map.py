"""SD map reader (thesis 3.3.1): known-answer OSM XML, the real extracts, and bad input."""

import bz2

import numpy as np
import pytest

from src.maps import MapFormatError, read_osm
from src.maps.osm_reader import parse_maxspeed, way_attributes
from tests.helpers.paths import REAL_DATA as REAL

# A T junction: a two-way main road (3 nodes) and a one-way side road joining at its middle node.
OSM_T = """<?xml version='1.0' encoding='UTF-8'?>
<osm version="0.6">
  <node id="1" lat="48.0000" lon="10.0000"/>
  <node id="2" lat="48.0000" lon="10.0010"/>
  <node id="3" lat="48.0000" lon="10.0020"/>
  <node id="4" lat="48.0010" lon="10.0010"/>
  <node id="5" lat="48.0020" lon="10.0010"/>
  <way id="10"><nd ref="1"/><nd ref="2"/><nd ref="3"/>
    <tag k="highway" v="secondary"/><tag k="name" v="Main"/><tag k="lanes" v="4"/><tag k="maxspeed" v="30 mph"/></way>
  <way id="11"><nd ref="5"/><nd ref="4"/><nd ref="2"/>
    <tag k="highway" v="residential"/><tag k="oneway" v="yes"/></way>
  <way id="12"><nd ref="4"/><nd ref="5"/><tag k="highway" v="footway"/></way>
</osm>
"""


@pytest.fixture
def t_file(tmp_path):
    p = tmp_path / "t.osm"
    p.write_text(OSM_T)
    return p


def test_t_junction_topology_and_attributes(t_file):
    m = read_osm(t_file)
    kinds = sorted(n.kind for n in m.nodes.values())
    assert kinds == ["intersection", "terminal", "terminal", "terminal"]
    assert len(m.edges) == 3
    main = [e for e in m.edges if e.name == "Main"]
    assert len(main) == 2 and all(e.lanes_forward == 2 and e.lanes_backward == 2 for e in main)
    assert all(abs(e.speed_limit_mps - 30 * 0.44704) < 1e-9 for e in main)
    side = [e for e in m.edges if e.highway == "residential"][0]
    assert side.oneway and side.lanes_backward == 0
    # one-way direction kept: the side road runs from node 5 (north) to the junction
    assert side.polyline[0, 1] > side.polyline[-1, 1]
    # 0.001 deg of longitude at 48 deg N is 74.4 m; of latitude 111.2 m (UTM scale ~0.9996-1.0004)
    assert abs(main[0].length - 74.4) < 0.5
    assert abs(side.length - 2 * 111.2) < 1.0
    assert m.epsg == 32632


def test_bz2_and_pbf_real_extracts(tmp_path, t_file):
    z = tmp_path / "t.osm.bz2"
    z.write_bytes(bz2.compress(t_file.read_bytes()))
    assert len(read_osm(z).edges) == 3
    oak = read_osm(REAL / "sd_maps" / "West-Oakland.osm.bz2")
    fin = read_osm(REAL / "sd_maps" / "test.osm.pbf", largest_component=True)
    rural = read_osm(REAL / "sd_maps" / "planet_10.068_48.135_10.071_48.137.osm")
    for m, epsg in ((oak, 32610), (fin, 32635), (rural, 32632)):
        assert m.epsg == epsg and m.total_length() > 300
        assert any(n.kind == "intersection" for n in m.nodes.values())
    assert len(fin.components()) == 1 and fin.total_length() > 40_000


def test_tag_parsing():
    assert parse_maxspeed("50") == pytest.approx(50 / 3.6)
    assert parse_maxspeed("10 knots") == pytest.approx(5.14444)
    assert parse_maxspeed("DE:urban") is None and parse_maxspeed(None) is None
    a = way_attributes({"highway": "primary", "oneway": "-1", "lanes": "2"})
    assert a["oneway"] and a["reverse"] and a["lanes_forward"] == 2 and a["lanes_backward"] == 0
    b = way_attributes({"highway": "primary", "lanes": "3", "lanes:forward": "2"})
    assert (b["lanes_forward"], b["lanes_backward"]) == (2, 1)


def test_bad_input_names_the_file(tmp_path):
    with pytest.raises(MapFormatError, match="no such file"):
        read_osm(tmp_path / "missing.osm")
    junk = tmp_path / "junk.osm"
    junk.write_text("this is not xml")
    with pytest.raises(MapFormatError, match="junk.osm"):
        read_osm(junk)
    empty = tmp_path / "empty.osm"
    empty.write_text("<osm version='0.6'><node id='1' lat='0' lon='0'/></osm>")
    with pytest.raises(MapFormatError, match="no ways tagged highway"):
        read_osm(empty)


def test_transform_and_components(grid_map):
    moved = grid_map.transformed(10.0, -5.0, np.pi / 2)
    assert np.allclose(moved.nodes[1].xy, [10.0, 95.0])
    assert len(grid_map.components()) == 1
