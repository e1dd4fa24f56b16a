"""Fault cases of the Lanelet2 reader (src.maps.lanelet2_reader, thesis 4.3.1): bad OSM-XML lanelet maps.

Each case writes a one-lanelet map (two boundary ways, one relation) with one fault, or damages
the real Karlsruhe map, and reads it with ``read_lanelet2``. A node whose lat/lon is not a number
in range (lanelet2 reads 'abc' as 0, a point 5,000 km away), files that are not well-formed XML,
dangling references and degenerate bounds must raise a MapFormatError naming the file and the
element. "Whole" for fuzzed maps is cases_commonroad's ``whole_map``.
"""

from __future__ import annotations

from pathlib import Path

from tests.faults.cases_commonroad import whole_map
from tests.faults.cases_osm import digit_fuzz_cases
from tests.faults.fuzz import fuzz_cases
from tests.faults.harness import Case
from tests.helpers.real_maps import KARLSRUHE

C = "lanelet2_reader"
F_BARE = "Bare exceptions instead of the project's own error classes"
F_COORD = "coordinates beyond a configured bound (lat/lon out of range)"


def ll2_text(lat2="49.0", lon2="8.401", extra_tag="", encoding="UTF-8", right_way="20", right_nodes=("1", "2"),
             one_way="yes") -> str:
    nodes = [("1", "49.0", "8.4"), ("2", lat2, lon2), ("3", "49.00004", "8.4"), ("4", "49.00004", "8.401")]
    s = f"<?xml version='1.0' encoding='{encoding}'?>\n<osm version='0.6' generator='faults'>"
    s += "".join(f"<node id='{i}' lat='{a}' lon='{o}'/>" for i, a, o in nodes)
    s += "<way id='10'><nd ref='3'/><nd ref='4'/><tag k='type' v='line_thin'/><tag k='subtype' v='solid'/></way>"
    s += "<way id='20'>" + "".join(f"<nd ref='{r}'/>" for r in right_nodes) + "<tag k='type' v='curbstone'/></way>"
    s += (f"<relation id='100'><member type='way' ref='10' role='left'/><member type='way' ref='{right_way}' "
          f"role='right'/><tag k='type' v='lanelet'/><tag k='subtype' v='road'/><tag k='location' v='urban'/>"
          f"<tag k='one_way' v='{one_way}'/>{extra_tag}</relation></osm>")
    return s


def _read(path):
    from src.maps.lanelet2_reader import read_lanelet2

    return read_lanelet2(path)


def _write(tmp: Path, data, name: str = "ll.osm") -> Path:
    p = tmp / name
    p.write_bytes(data.encode() if isinstance(data, str) else data)
    return p


def text(data):
    return lambda tmp: _read(_write(tmp, data))


def _two_way_ok(m) -> None:
    whole_map(m)
    assert set(m.lanes) == {100, -100} and m.lanes[100].twin == -100


def _cut(frac: float):
    def run(tmp):
        data = KARLSRUHE.read_bytes()
        return _read(_write(tmp, data[: int(frac * len(data))]))
    return run


def _copy(tmp):
    return _write(tmp, KARLSRUHE.read_bytes())


def cases() -> list[Case]:
    out = [
        Case(C, "node_lat_not_a_number", text(ll2_text(lat2="abc")), mentions=("ll.osm", "node 2", "lat"),
             finding=F_COORD),
        Case(C, "node_lat_nan", text(ll2_text(lat2="nan")), mentions=("ll.osm", "node 2", "lat"), finding=F_COORD),
        Case(C, "node_lat_1e300", text(ll2_text(lat2="1e300")), mentions=("ll.osm", "node 2", "lat"), finding=F_COORD),
        Case(C, "node_lat_95", text(ll2_text(lat2="95")), mentions=("ll.osm", "node 2", "lat"), finding=F_COORD),
        Case(C, "node_lon_minus_181", text(ll2_text(lon2="-181")), mentions=("ll.osm", "node 2", "lon"),
             finding=F_COORD),
        Case(C, "node_without_lat", text(ll2_text().replace("<node id='2' lat='49.0' ", "<node id='2' ")),
             mentions=("ll.osm", "node 2"), finding=F_COORD),
        Case(C, "non_utf8_tag_value", lambda tmp: _read(_write(tmp, ll2_text(extra_tag="<tag k='name' v='\xff'/>")
                                                               .encode("latin-1"))),
             mentions=("ll.osm", "not a readable Lanelet2"), finding=F_BARE),
        Case(C, "unknown_encoding", text(ll2_text(encoding="klingon")), mentions=("ll.osm", "not a readable Lanelet2"),
             finding=F_BARE),
        Case(C, "dangling_bound_reference", text(ll2_text(right_way="99")), mentions=("ll.osm", "99"),
             finding=F_BARE),
        Case(C, "bound_with_one_node", text(ll2_text(right_nodes=("1",))), mentions=("ll.osm", "lanelet 100", "1 point"),
             finding=F_BARE),
        Case(C, "bound_node_missing", text(ll2_text(right_nodes=("1", "77"))), mentions=("ll.osm",), finding=F_BARE),
        Case(C, "no_lanelet_relation", text(ll2_text().replace("v='lanelet'", "v='multipolygon'")),
             mentions=("ll.osm", "no lanelet relations"), finding=F_BARE),
        Case(C, "two_way_lanelet_is_twinned", text(ll2_text(one_way="no")), expect="safe", check=_two_way_ok,
             finding="a valid map"),
        Case(C, "empty_file", text(b""), mentions=("ll.osm",), finding=F_BARE),
        Case(C, "directory_in_place_of_file", lambda tmp: _read((tmp / "ll.osm").mkdir() or tmp / "ll.osm"),
             mentions=("ll.osm", "directory"), finding=F_BARE),
        Case(C, "truncated_real_map", _cut(0.5), mentions=("ll.osm", "not a readable Lanelet2"), needs=(KARLSRUHE,),
             finding="Truncated binaries are rejected"),
    ]
    out += fuzz_cases(C, "fuzz_karlsruhe", _copy, _read, lambda r, ref: whole_map(r), seed=51, n_flips=4,
                      n_truncations=2, needs=(KARLSRUHE,))
    out += digit_fuzz_cases(C, "digits_karlsruhe", KARLSRUHE, _copy, _read, lambda r, ref: whole_map(r), seed=52)
    return out
