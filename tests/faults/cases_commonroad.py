"""Fault cases of the CommonRoad reader (src.maps.commonroad_reader, thesis 4.3.1): bad scenarios.

Each case writes a small CommonRoad scenario (two lanelets in a row) with one fault, or damages
a real one, and reads it with ``read_commonroad``. A coordinate or translation that is not finite
or lies beyond ``MAX_ABS_COORD_M``, bad ids and references, and files that are not well-formed
XML must raise a MapFormatError naming the file, the lanelet and the element.

Fuzzed real scenarios: "whole" is what ``HDMap.validate`` guarantees (every boundary finite and
within the bound, every reference resolved) plus the map's layers being built (every lane in a
road or an intersection). A flipped byte may legally change the map (a laneletType that becomes
a sidewalk drops that lanelet, a digit moves a point), so equality is not asked.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from src.maps.hd_map import HDMap
from src.maps.sd_map import MAX_ABS_COORD_M
from tests.faults.fuzz import fuzz_cases
from tests.faults.cases_osm import digit_fuzz_cases
from tests.faults.harness import Case
from tests.helpers.real_maps import A9, ANGLET

C = "commonroad_reader"
F_BIG = "CommonRoad x=1e300 -> \"negative dimensions are not allowed\""
F_BARE = "Bare exceptions instead of the project's own error classes"


def bound(side: str, pts) -> str:
    return (f"<{side}Bound>" + "".join(f"<point><x>{x}</x><y>{y}</y></point>" for x, y in pts)
            + f"<lineMarking>dashed</lineMarking></{side}Bound>")


def lanelet(lid, x0=0.0, left=None, right=None, extra="") -> str:
    left = left or [(x0, 2.0), (x0 + 10, 2.0)]
    right = right or [(x0, -2.0), (x0 + 10, -2.0)]
    return f'<lanelet id="{lid}">{bound("left", left)}{bound("right", right)}{extra}</lanelet>'


def scenario(*lanelets: str, location: str = "", encoding: str = "UTF-8") -> str:
    body = "".join(lanelets) or (lanelet(1, extra='<successor ref="2"/>') + lanelet(2, 10.0, extra='<predecessor ref="1"/>'))
    return (f"<?xml version='1.0' encoding='{encoding}'?>\n<commonRoad commonRoadVersion=\"2020a\" benchmarkID=\"T\">"
            f"{location}{body}</commonRoad>")


def geo(tx="0.0", ty="0.0", surface="+proj=utm +zone=32 +ellps=WGS84") -> str:
    return (f"<location><geoNameId>1</geoNameId><gpsLatitude>48.0</gpsLatitude><gpsLongitude>10.0</gpsLongitude>"
            f"<geoTransformation><geoReferenceSurface>{surface}</geoReferenceSurface><xTranslation>{tx}</xTranslation>"
            f"<yTranslation>{ty}</yTranslation></geoTransformation></location>")


def _read(path):
    from src.maps.commonroad_reader import read_commonroad

    return read_commonroad(path)


def _write(tmp: Path, data, name: str = "scen.xml") -> Path:
    p = tmp / name
    p.write_bytes(data.encode() if isinstance(data, str) else data)
    return p


def text(data):
    return lambda tmp: _read(_write(tmp, data))


def whole_map(m) -> None:
    """Module doc: validated, finite, layers built."""
    assert isinstance(m, HDMap), f"returned {type(m).__name__}"
    m.validate()
    for ln in m.lanes.values():
        for p in (ln.left, ln.right):
            assert np.isfinite(p).all() and np.abs(p).max() <= MAX_ABS_COORD_M, f"lane {ln.id} boundary"
        assert ln.road_id != -1 or ln.intersection_id != -1, f"lane {ln.id} is in no road or intersection"


def _self_successor_ok(m) -> None:
    whole_map(m)
    assert m.lanes[1].successors == (1,) and len(m.lanes) == 1


def _cut(src: Path, frac: float):
    def run(tmp):
        data = src.read_bytes()
        return _read(_write(tmp, data[: int(frac * len(data))]))
    return run


def _copy(src: Path):
    return lambda tmp: _write(tmp, src.read_bytes())


def cases() -> list[Case]:
    out = [
        Case(C, "x_1e300", text(scenario(lanelet(1, left=[(0, 2), ("1e300", 2)]))),
             mentions=("scen.xml", "lanelet 1 leftBound", "<x>"), finding=F_BIG),
        Case(C, "y_minus_1e300", text(scenario(lanelet(1, right=[(0, "-1e300"), (10, -2)]))),
             mentions=("scen.xml", "lanelet 1 rightBound", "<y>"), finding=F_BIG),
        Case(C, "x_1e8_beyond_bound", text(scenario(lanelet(1, left=[(0, 2), ("1e8", 2)]))),
             mentions=("scen.xml", "lanelet 1 leftBound", "<x>"), finding=F_BIG),
        Case(C, "x_nan", text(scenario(lanelet(1, left=[("nan", 2), (10, 2)]))),
             mentions=("scen.xml", "lanelet 1 leftBound", "<x>"), finding=F_BIG),
        Case(C, "y_inf", text(scenario(lanelet(1, right=[(0, "inf"), (10, -2)]))),
             mentions=("scen.xml", "lanelet 1 rightBound", "<y>"), finding=F_BIG),
        Case(C, "x_not_a_number", text(scenario(lanelet(1, left=[("ten", 2), (10, 2)]))),
             mentions=("scen.xml", "lanelet 1 leftBound", "<x>"), finding=F_BARE),
        Case(C, "bound_with_one_point", text(scenario(lanelet(1, right=[(0, -2)]))),
             mentions=("scen.xml", "lanelet 1 rightBound", "1 point"), finding=F_BARE),
        Case(C, "x_translation_not_a_number", text(scenario(location=geo(tx="abc"))),
             mentions=("scen.xml", "xTranslation"), finding=F_BARE),
        Case(C, "y_translation_1e300", text(scenario(location=geo(ty="1e300"))),
             mentions=("scen.xml", "yTranslation"), finding=F_BIG),
        Case(C, "georeference_not_a_proj_string", text(scenario(location=geo(surface="+proj=nonsense"))),
             mentions=("scen.xml", "geoReferenceSurface"), finding=F_BARE),
        Case(C, "lanelet_id_not_integer", text(scenario(lanelet("one"))), mentions=("scen.xml", "lanelet id"),
             finding=F_BARE),
        Case(C, "lanelet_defined_twice", text(scenario(lanelet(1), lanelet(1, 10.0))),
             mentions=("scen.xml", "lanelet 1 defined twice"), finding=F_BARE),
        Case(C, "successor_ref_not_integer", text(scenario(lanelet(1, extra='<successor ref="x2"/>'))),
             mentions=("scen.xml", "lanelet 1 <successor>"), finding=F_BARE),
        Case(C, "successor_dangling", text(scenario(lanelet(1, extra='<successor ref="77"/>'))),
             mentions=("scen.xml", "successor ref 77"), finding=F_BARE),
        Case(C, "driving_dir_unknown", text(scenario(lanelet(1, extra='<adjacentLeft ref="1" drivingDir="up"/>'))),
             mentions=("scen.xml", "drivingDir"), finding=F_BARE),
        Case(C, "own_successor_is_kept", text(scenario(lanelet(1, extra='<successor ref="1"/>'))), expect="safe",
             check=_self_successor_ok, finding="a valid but odd topology"),
        Case(C, "zero_width_lanelet_is_whole", text(scenario(lanelet(1, left=[(0, 0), (10, 0)], right=[(0, 0), (10, 0)]))),
             expect="safe", check=whole_map, finding="a valid but odd geometry"),
        Case(C, "non_utf8_bytes", lambda tmp: _read(_write(tmp, scenario().replace('benchmarkID="T"', 'benchmarkID="\xff"')
                                                           .encode("latin-1"))),
             mentions=("scen.xml", "not well-formed XML"), finding=F_BARE),
        Case(C, "unknown_encoding", text(scenario(encoding="klingon")), mentions=("scen.xml", "not well-formed XML"),
             finding=F_BARE),
        Case(C, "entity_expansion", text(scenario().replace(
            "<commonRoad ", "<!DOCTYPE commonRoad [<!ENTITY a 'aaaaaaaaaa'>"
            + "".join(f"<!ENTITY a{i + 1} '{('&a;' if i == 0 else f'&a{i};') * 10}'>" for i in range(8))
            + "]><commonRoad ", 1).replace('benchmarkID="T"', 'benchmarkID="&a8;"')),
             expect="any", check=whole_map, finding=F_BARE, timeout_s=10),
        Case(C, "empty_file", text(b""), mentions=("scen.xml", "not well-formed XML"), finding=F_BARE),
        Case(C, "directory_in_place_of_file", lambda tmp: _read((tmp / "scen.xml").mkdir() or tmp / "scen.xml"),
             mentions=("scen.xml", "directory"), finding=F_BARE),
        Case(C, "missing_file", lambda tmp: _read(tmp / "none.xml"), mentions=("none.xml", "no such file"),
             finding=F_BARE),
        Case(C, "truncated_real_scenario", _cut(ANGLET, 0.4), mentions=("scen.xml", "not well-formed XML"),
             needs=(ANGLET,), finding="Truncated binaries are rejected"),
    ]
    out += fuzz_cases(C, "fuzz_anglet", _copy(ANGLET), _read, lambda r, ref: whole_map(r), seed=41, needs=(ANGLET,))
    out += fuzz_cases(C, "fuzz_a9", _copy(A9), _read, lambda r, ref: whole_map(r), seed=42, n_flips=4,
                      n_truncations=1, needs=(A9,))
    out += digit_fuzz_cases(C, "digits_anglet", ANGLET, _copy(ANGLET), _read, lambda r, ref: whole_map(r), seed=43)
    out += digit_fuzz_cases(C, "digits_a9", A9, _copy(A9), _read, lambda r, ref: whole_map(r), seed=44)
    return out
