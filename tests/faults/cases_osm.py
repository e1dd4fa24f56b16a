"""Fault cases of the OSM reader (src.maps.osm_reader, thesis 3.3.1): bad tags, coordinates and files.

Each case writes a small OSM XML extract (or damages a real one) and reads it with ``read_osm``.
Impossible lane counts and speeds, out-of-range node locations and unreadable files must raise a
MapFormatError naming the file, the way or node and the tag; OSM noise that says nothing
impossible (lanes='two', maxspeed='none', lanes='1.5') keeps its documented default.

Fuzzed real extracts: "whole" is what ``SDMap.validate`` guarantees (every polyline finite and
within ``MAX_ABS_COORD_M``, lane counts and speed limits in range) plus at least one edge of
positive length. A flipped byte may legally change the map (a highway value no longer drivable
drops that way, a flipped digit moves a node), so equality with the pristine map is not asked.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from src.maps.sd_map import MAX_LANES, MAX_SPEED_KMH, SDMap
from tests.faults.fuzz import Mutation, fuzz_cases, mutated_case
from tests.faults.harness import Case
from tests.helpers.paths import REAL_DATA

C = "osm_reader"
RURAL = REAL_DATA / "sd_maps" / "planet_10.068_48.135_10.071_48.137.osm"
OAKLAND = REAL_DATA / "sd_maps" / "West-Oakland.osm.bz2"
PBF = REAL_DATA / "sd_maps" / "test.osm.pbf"
NODES = (("48.0", "10.0"), ("48.001", "10.001"), ("48.002", "10.0"))


def osm_text(tags: dict, nodes=NODES, way_refs=None) -> str:
    """One way (id 10) through ``nodes`` (ids 1..n) with ``tags``."""
    out = ["<?xml version='1.0' encoding='UTF-8'?>", "<osm version='0.6' generator='faults'>"]
    out += [f"<node id='{i + 1}' lat='{lat}' lon='{lon}'/>" for i, (lat, lon) in enumerate(nodes)]
    refs = way_refs if way_refs is not None else range(1, len(nodes) + 1)
    out.append("<way id='10'>" + "".join(f"<nd ref='{r}'/>" for r in refs)
               + "".join(f"<tag k='{k}' v='{v}'/>" for k, v in tags.items()) + "</way>")
    out.append("</osm>")
    return "\n".join(out)


def _read(path):
    from src.maps.osm_reader import read_osm

    return read_osm(path)


def _write(tmp: Path, text: str | bytes, name: str = "map.osm") -> Path:
    p = tmp / name
    p.write_bytes(text.encode() if isinstance(text, str) else text)
    return p


def tagged(extra: dict):
    return lambda tmp: _read(_write(tmp, osm_text({"highway": "primary", **extra})))


def whole(sd) -> None:
    """The SDMap is whole and finite (module doc)."""
    assert isinstance(sd, SDMap), f"returned {type(sd).__name__}, not an SDMap"
    sd.validate()
    assert sd.edges and sd.total_length() > 0, "no road of positive length"
    for e in sd.edges:
        assert np.isfinite(e.polyline).all(), f"edge {e.id} has non-finite points"
        assert 1 <= e.lanes_forward + e.lanes_backward <= MAX_LANES, f"edge {e.id} lanes {e.lanes_forward}/{e.lanes_backward}"
        assert e.speed_limit_mps is None or 0 < e.speed_limit_mps <= MAX_SPEED_KMH / 3.6


def lanes_are(fwd: int, bwd: int, speed=None):
    def check(sd):
        whole(sd)
        e = sd.edges[0]
        assert (e.lanes_forward, e.lanes_backward) == (fwd, bwd), f"lanes {e.lanes_forward}/{e.lanes_backward}"
        assert e.speed_limit_mps == speed or (speed is not None and abs(e.speed_limit_mps - speed) < 1e-9), \
            f"speed {e.speed_limit_mps}"
    return check


def _truncated(src: Path, frac: float, name: str):
    def run(tmp):
        data = src.read_bytes()
        return _read(_write(tmp, data[: int(frac * len(data))], name))
    return run


def _fuzz_build(src: Path, name: str):
    def build(tmp):
        return _write(tmp, src.read_bytes(), name)
    return build


def digit_flips(src: Path, seed: int, n_cases: int = 6, per_case: int = 2) -> list[Mutation]:
    """Seeded mutations that replace digits of ``src`` by other digits: the file stays well-formed
    XML (random bytes almost never do), so these reach the readers' value checks. Empty without ``src``."""
    if not Path(src).is_file():
        return []
    data = Path(src).read_bytes()
    digits = np.flatnonzero((np.frombuffer(data, np.uint8) >= 48) & (np.frombuffer(data, np.uint8) <= 57))
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n_cases):
        at = rng.choice(digits, per_case, replace=False)
        out.append(Mutation(tuple(((int(i) + 0.5) / len(data), int(rng.integers(48, 58))) for i in at)))
    return out


def digit_fuzz_cases(component: str, name: str, src: Path, build, read, check, seed: int, **kw) -> list[Case]:
    return [mutated_case(component, name, build, read, check, m, needs=(src,), **kw)
            for m in digit_flips(src, seed)]


def cases() -> list[Case]:
    F_LANES = "OSM with lanes=99999999999"
    F_SPEED = "maxspeed of 1e20 km/h"
    F_ZERO = "0/0 lanes"
    F_INF = "OSM lanes=inf -> OverflowError"
    F_BARE = "Bare exceptions instead of the project's own error classes"
    out = [
        Case(C, "lanes_99999999999", tagged({"lanes": "99999999999"}), mentions=("map.osm", "way 10", "lanes="), finding=F_LANES),
        Case(C, "lanes_17", tagged({"lanes": "17"}), mentions=("map.osm", "way 10", "lanes="), finding=F_LANES),
        Case(C, "lanes_inf", tagged({"lanes": "inf"}), mentions=("map.osm", "way 10", "lanes="), finding=F_INF),
        Case(C, "lanes_nan", tagged({"lanes": "nan"}), mentions=("map.osm", "lanes="), finding=F_INF),
        Case(C, "lanes_negative", tagged({"lanes": "-2"}), mentions=("map.osm", "lanes="), finding=F_LANES),
        Case(C, "lanes_zero", tagged({"lanes": "0"}), mentions=("map.osm", "lanes="), finding=F_ZERO),
        Case(C, "lanes_fwd_bwd_zero", tagged({"lanes:forward": "0", "lanes:backward": "0"}),
             mentions=("map.osm", "way 10", "lanes:forward=0", "lanes:backward=0"), finding=F_ZERO),
        Case(C, "oneway_lanes_forward_zero", tagged({"oneway": "yes", "lanes:forward": "0"}),
             mentions=("map.osm", "lanes:forward=0"), finding=F_ZERO),
        Case(C, "lanes_forward_1e6", tagged({"lanes:forward": "1e6"}), mentions=("map.osm", "lanes:forward"), finding=F_LANES),
        Case(C, "lanes_directions_sum_20", tagged({"lanes:forward": "10", "lanes:backward": "10"}),
             mentions=("map.osm", "lanes:forward + lanes:backward"), finding=F_LANES),
        Case(C, "maxspeed_1e20_kmh", tagged({"maxspeed": "1" + "0" * 20}), mentions=("map.osm", "way 10", "maxspeed"),
             finding=F_SPEED),
        Case(C, "maxspeed_1000_mph", tagged({"maxspeed": "1000 mph"}), mentions=("map.osm", "maxspeed"), finding=F_SPEED),
        Case(C, "maxspeed_250", tagged({"maxspeed": "250"}), mentions=("map.osm", "maxspeed"), finding=F_SPEED),
        Case(C, "maxspeed_zero", tagged({"maxspeed": "0"}), mentions=("map.osm", "maxspeed"), finding=F_SPEED),
        # OSM noise that is not impossible: the documented defaults
        Case(C, "lanes_not_a_number_defaults", tagged({"lanes": "two"}), expect="safe", check=lanes_are(1, 1),
             finding=F_LANES),
        Case(C, "lanes_wide_single_lane", tagged({"lanes": "1.5", "oneway": "yes"}), expect="safe",
             check=lanes_are(1, 0), finding=F_LANES),
        Case(C, "maxspeed_none_is_no_limit", tagged({"maxspeed": "none", "lanes": "4"}), expect="safe",
             check=lanes_are(2, 2), finding=F_SPEED),
        Case(C, "maxspeed_mph_converted", tagged({"maxspeed": "30 mph"}), expect="safe",
             check=lanes_are(1, 1, 30 * 0.44704), finding=F_SPEED),
        Case(C, "lanes_semicolon_list", tagged({"lanes": "2;3"}), expect="safe", check=lanes_are(1, 1),
             finding=F_LANES),
        # node locations
        Case(C, "node_lat_95", lambda tmp: _read(_write(tmp, osm_text({"highway": "primary"}, nodes=(("95", "10"),) + NODES[1:]))),
             mentions=("map.osm", "node 1", "way 10", "lat"), finding="coordinates beyond a configured bound"),
        Case(C, "node_lon_200", lambda tmp: _read(_write(tmp, osm_text({"highway": "primary"}, nodes=(("48", "200"),) + NODES[1:]))),
             mentions=("map.osm", "node 1", "lon"), finding="coordinates beyond a configured bound"),
        Case(C, "node_lat_nan", lambda tmp: _read(_write(tmp, osm_text({"highway": "primary"}, nodes=(("nan", "10"),) + NODES[1:]))),
             mentions=("map.osm", "not a readable OSM"), finding="coordinates beyond a configured bound"),
        Case(C, "node_lat_1e30", lambda tmp: _read(_write(tmp, osm_text({"highway": "primary"}, nodes=(("1e30", "10"),) + NODES[1:]))),
             mentions=("map.osm", "not a readable OSM"), finding="coordinates beyond a configured bound"),
        Case(C, "all_nodes_at_one_place", lambda tmp: _read(_write(tmp, osm_text({"highway": "primary"},
                                                                                nodes=(NODES[0],) * 3))),
             mentions=("map.osm", "one location"), finding=F_BARE),
        Case(C, "way_nodes_all_missing", lambda tmp: _read(_write(tmp, osm_text({"highway": "primary"}, way_refs=(7, 8, 9)))),
             mentions=("map.osm", "fewer than 2 located nodes"), finding=F_BARE),
        Case(C, "spans_two_utm_zones", lambda tmp: _read(_write(tmp, osm_text({"highway": "primary"},
                                                                             nodes=(("48", "8"), ("48", "14"), ("48", "20"))))),
             mentions=("map.osm", "UTM zone"), finding="coordinates beyond a configured bound"),
        # files
        Case(C, "non_utf8_tag_value", lambda tmp: _read(_write(tmp, osm_text({"highway": "primary", "name": "\xff\xfe"})
                                                              .encode("latin-1"))),
             mentions=("map.osm", "not a readable OSM"), finding=F_BARE),
        Case(C, "directory_in_place_of_file", lambda tmp: _read((tmp / "map.osm").mkdir() or tmp / "map.osm"),
             mentions=("map.osm", "directory"), finding=F_BARE),
        Case(C, "missing_file", lambda tmp: _read(tmp / "nope.osm"), mentions=("nope.osm", "no such file"), finding=F_BARE),
        Case(C, "empty_file", lambda tmp: _read(_write(tmp, b"")), mentions=("map.osm",), finding=F_BARE),
        Case(C, "binary_garbage", lambda tmp: _read(_write(tmp, bytes(range(256)) * 8)), mentions=("map.osm",),
             finding=F_BARE),
        Case(C, "xml_entity_expansion", lambda tmp: _read(_write(tmp, osm_text({"highway": "primary", "name": "&b;"}).replace(
            "<osm ", "<!DOCTYPE osm [<!ENTITY a 'aaaaaaaaaa'><!ENTITY b '&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;'>]><osm ", 1))),
             mentions=("map.osm",), finding=F_BARE),
        Case(C, "no_drivable_way", lambda tmp: _read(_write(tmp, osm_text({"highway": "footway"}))),
             mentions=("map.osm", "no ways tagged highway"), finding=F_BARE),
        Case(C, "truncated_xml", _truncated(RURAL, 0.5, "rural.osm"), mentions=("rural.osm",), needs=(RURAL,),
             finding="Truncated binaries are rejected"),
        Case(C, "truncated_bz2", _truncated(OAKLAND, 0.6, "oak.osm.bz2"), mentions=("oak.osm.bz2",), needs=(OAKLAND,),
             finding="Truncated binaries are rejected"),
        Case(C, "truncated_pbf", _truncated(PBF, 0.5, "t.osm.pbf"), mentions=("t.osm.pbf",), needs=(PBF,),
             finding="Truncated binaries are rejected"),
    ]
    out += fuzz_cases(C, "fuzz_rural_xml", _fuzz_build(RURAL, "rural.osm"), _read, lambda r, ref: whole(r),
                      seed=21, needs=(RURAL,))
    out += fuzz_cases(C, "fuzz_oakland_bz2", _fuzz_build(OAKLAND, "oak.osm.bz2"), _read, lambda r, ref: whole(r),
                      seed=22, n_flips=3, n_truncations=2, needs=(OAKLAND,))
    out += fuzz_cases(C, "fuzz_finland_pbf", _fuzz_build(PBF, "t.osm.pbf"), _read, lambda r, ref: whole(r),
                      seed=23, n_flips=4, n_truncations=2, needs=(PBF,))
    out += digit_fuzz_cases(C, "digits_rural_xml", RURAL, _fuzz_build(RURAL, "rural.osm"), _read,
                            lambda r, ref: whole(r), seed=24)
    return out
