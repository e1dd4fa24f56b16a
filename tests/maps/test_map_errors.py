"""Bad map files raise MapFormatError naming the file and the element (readers of thesis 3.3.1 / 4.3.1)."""

import re

import pytest

from src.maps.errors import MapFormatError
from src.maps.hd_loader import load_hd_map
from tests.helpers.paths import need
from tests.helpers.real_maps import ANGLET, KARLSRUHE, SD_DIR

LANELET = """<lanelet id="{id}">
  <leftBound><point><x>0</x><y>2</y></point><point><x>10</x><y>2</y></point></leftBound>
  {right}
  {extra}
</lanelet>"""
RIGHT = "<rightBound><point><x>0</x><y>-2</y></point><point><x>10</x><y>-2</y></point></rightBound>"


def commonroad(*lanelets: str) -> str:
    return "<?xml version='1.0'?>\n<commonRoad commonRoadVersion=\"2020a\">" + "".join(lanelets) + "</commonRoad>"


def raises_naming(path, *words):
    with pytest.raises(MapFormatError) as info:
        load_hd_map(path)
    msg = str(info.value)
    assert str(path) in msg
    for w in words:
        assert re.search(w, msg), (w, msg)
    return msg


def test_non_map_xml(tmp_path):
    p = tmp_path / "catalog.xml"
    p.write_text("<?xml version='1.0'?>\n<!-- a comment --><catalog><book id='1'/></catalog>")
    raises_naming(p, r"root element <catalog>", "Lanelet2", "CommonRoad")


def test_not_xml_at_all(tmp_path):
    p = tmp_path / "noise.osm"
    p.write_bytes(b"\x00\x01binary")
    raises_naming(p, "no XML element")
    raises_naming(tmp_path / "missing.xml", "no such file")


def test_truncated_lanelet2_file(tmp_path):
    p = tmp_path / "truncated.osm"
    p.write_bytes(need(KARLSRUHE).read_bytes()[:300_000])
    raises_naming(p, "not a readable Lanelet2")


def test_truncated_commonroad_file(tmp_path):
    p = tmp_path / "truncated.xml"
    p.write_bytes(need(ANGLET).read_bytes()[:50_000])
    raises_naming(p, "not well-formed XML")


def test_lanelet2_dangling_reference(tmp_path):
    text = need(KARLSRUHE).read_text()
    i = text.index("<relation id='42440'")
    j = text.index("type='way' ref='", i) + len("type='way' ref='")
    k = text.index("'", j)
    p = tmp_path / "dangling.osm"
    p.write_text(text[:j] + "999999999" + text[k:])
    raises_naming(p, "42440", "999999999")


def test_plain_osm_is_not_lanelet2():
    raises_naming(need(SD_DIR / "planet_10.068_48.135_10.071_48.137.osm"), "not a Lanelet2 map")
    raises_naming(need(SD_DIR / "test.osm.pbf"), "no XML element")


def test_commonroad_missing_bound(tmp_path):
    p = tmp_path / "nobound.xml"
    p.write_text(commonroad(LANELET.format(id=1, right=RIGHT, extra=""), LANELET.format(id=7, right="", extra="")))
    raises_naming(p, "lanelet 7 rightBound missing")


def test_commonroad_short_bound_and_bad_number(tmp_path):
    p = tmp_path / "short.xml"
    p.write_text(commonroad(LANELET.format(id=3, right="<rightBound><point><x>0</x><y>1</y></point></rightBound>",
                                           extra="")))
    raises_naming(p, "lanelet 3 rightBound has 1 point")
    p.write_text(commonroad(LANELET.format(id=4, right=RIGHT.replace("<x>10</x>", "<x>ten</x>"), extra="")))
    raises_naming(p, "lanelet 4 rightBound", "<x>", "float")


def test_commonroad_dangling_reference(tmp_path):
    p = tmp_path / "dangling.xml"
    p.write_text(commonroad(LANELET.format(id=1, right=RIGHT, extra='<successor ref="55"/>')))
    raises_naming(p, "lanelet 1 successor ref 55")
    p.write_text(commonroad(LANELET.format(id=1, right=RIGHT, extra='<adjacentLeft ref="9" drivingDir="same"/>')))
    raises_naming(p, "lanelet 1 adjacentLeft ref 9")
    p.write_text(commonroad(LANELET.format(id=1, right=RIGHT, extra='<adjacentLeft ref="1" drivingDir="up"/>')))
    raises_naming(p, "lanelet 1 adjacentLeft drivingDir='up'")


def test_commonroad_reader_rejects_other_roots(tmp_path):
    from src.maps.commonroad_reader import read_commonroad

    with pytest.raises(MapFormatError, match=r"root element <osm>; expected <commonRoad>"):
        read_commonroad(need(KARLSRUHE))
    p = tmp_path / "empty.xml"
    p.write_text(commonroad())
    raises_naming(p, "no <lanelet> elements")


def test_osm_map_spanning_two_utm_zones_is_refused(tmp_path):
    """A road from 8.0 E to 20.0 E cannot be one UTM zone's metres: clear error naming the file."""
    from src.maps.osm_reader import read_osm

    p = tmp_path / "wide.osm"
    p.write_text("<?xml version='1.0'?>\n<osm version='0.6'>"
                 "<node id='1' lat='48.0' lon='8.0'/><node id='2' lat='48.0' lon='14.0'/><node id='3' lat='48.0' lon='20.0'/>"
                 "<way id='10'><nd ref='1'/><nd ref='2'/><nd ref='3'/><tag k='highway' v='primary'/></way></osm>")
    with pytest.raises(MapFormatError) as info:
        read_osm(p)
    msg = str(info.value)
    assert str(p) in msg and "outside UTM zone 32N" in msg and "lon 8.000..20.000" in msg


def test_utm_zone_check_accepts_the_margin_and_the_hemisphere():
    from src.geometry.utm import check_in_zone

    check_in_zone([9.0, 12.9, 5.1], [48.0, 48.1, 47.9], 32632)          # zone 32N: 6..12 E plus 1 deg
    with pytest.raises(ValueError, match="EPSG:32632"):
        check_in_zone([9.0], [-5.0], 32632)                             # southern hemisphere point
    with pytest.raises(ValueError, match="zone 32N"):
        check_in_zone([13.5], [48.0], 32632)
