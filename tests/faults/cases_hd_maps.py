"""Fault cases of the HD map front door and model (src.maps.hd_loader, hd_map, hd_structure; thesis 4.3.1).

``load_hd_map`` picks the reader by the file's first element; files that are neither Lanelet2
nor CommonRoad, unreadable or not files at all must raise a MapFormatError naming the file.
``HDMap`` itself refuses boundaries that are not finite or lie beyond ``MAX_ABS_COORD_M`` (the
backstop behind every reader), and the intersection polygon of a cluster kilometres wide is
rasterised on a coarser grid instead of allocating gigabytes. Fuzzed real maps go through
``load_hd_map`` (the Starnberg scenario); "whole" is cases_commonroad's ``whole_map``.

The Argoverse 2 vector maps in the real data folder have no reader in the project (HD maps are
read from Lanelet2 and CommonRoad only), so they have no cases here.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from src.maps.hd_map import HDLane, HDMap
from tests.faults.cases_commonroad import scenario, whole_map
from tests.faults.cases_lanelet2 import ll2_text
from tests.faults.cases_osm import digit_fuzz_cases
from tests.faults.fuzz import fuzz_cases
from tests.faults.harness import Case
from tests.helpers.real_maps import SD_DIR, STARNBERG

C = "hd_maps"
F_BIG = "CommonRoad x=1e300 -> \"negative dimensions are not allowed\""
F_BARE = "Bare exceptions instead of the project's own error classes"


def _load(path):
    from src.maps.hd_loader import load_hd_map

    return load_hd_map(path)


def _write(tmp: Path, data, name: str) -> Path:
    p = tmp / name
    p.write_bytes(data.encode() if isinstance(data, str) else data)
    return p


def load_bytes(data, name: str = "map.xml"):
    return lambda tmp: _load(_write(tmp, data, name))


def _lane(left, right=None) -> HDLane:
    left = np.asarray(left, float)
    right = np.asarray(right, float) if right is not None else left - [0.0, 3.5]
    return HDLane(id=1, left=left, right=right)


def _model(lane):
    return lambda tmp: HDMap({1: lane}, source=str(tmp / "model"))


def _wide_union(tmp):
    from src.maps.hd_structure import _union_polygon

    far = np.array([[0.0, 0.0], [2.0e6, 0.0], [2.0e6, 3.5], [0.0, 3.5], [0.0, 0.0]])
    near = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 30.0], [0.0, 30.0], [0.0, 0.0]])
    return _union_polygon([far, near])


def _ring_ok(ring) -> None:
    assert np.isfinite(ring).all() and len(ring) >= 4, f"ring of {len(ring)} points"
    assert ring[:, 0].max() > 1.9e6, "the far lane is not in the polygon"


def cases() -> list[Case]:
    out = [
        Case(C, "loader_binary_garbage", load_bytes(bytes(range(256)) * 4), mentions=("map.xml", "no XML element"),
             finding=F_BARE),
        Case(C, "loader_other_xml_root", load_bytes("<?xml version='1.0'?><catalog/>"),
             mentions=("map.xml", "root element <catalog>"), finding=F_BARE),
        Case(C, "loader_empty_file", load_bytes(b""), mentions=("map.xml",), finding=F_BARE),
        Case(C, "loader_directory", lambda tmp: _load((tmp / "map.xml").mkdir() or tmp / "map.xml"),
             mentions=("map.xml", "directory"), finding=F_BARE),
        Case(C, "loader_missing_file", lambda tmp: _load(tmp / "none.osm"), mentions=("none.osm", "no such file"),
             finding=F_BARE),
        Case(C, "loader_commonroad_x_1e300", load_bytes(scenario().replace("<x>10.0</x>", "<x>1e300</x>", 1)),
             mentions=("map.xml", "lanelet 1", "<x>"), finding=F_BIG),
        Case(C, "loader_lanelet2_lat_not_a_number", load_bytes(ll2_text(lat2="4g.0"), "map.osm"),
             mentions=("map.osm", "node 2", "lat"), finding="coordinates beyond a configured bound"),
        Case(C, "loader_plain_osm_is_not_lanelet2", lambda tmp: _load(_write(tmp, (SD_DIR / "planet_10.068_48.135_10.071_48.137.osm")
                                                                             .read_bytes(), "plain.osm")),
             mentions=("plain.osm", "not a Lanelet2 map"), needs=(SD_DIR / "planet_10.068_48.135_10.071_48.137.osm",),
             finding=F_BARE),
        Case(C, "model_boundary_1e300", _model(_lane([[0.0, 0.0], [1e300, 0.0]])), mentions=("model", "lane 1", "left"),
             finding=F_BIG),
        Case(C, "model_boundary_2e7", _model(_lane([[0.0, 0.0], [2e7, 0.0]])), mentions=("model", "lane 1", "within"),
             finding=F_BIG),
        Case(C, "model_boundary_nan", _model(_lane([[0.0, np.nan], [10.0, 0.0]])), mentions=("model", "lane 1", "finite"),
             finding=F_BIG),
        Case(C, "model_boundary_one_point", _model(_lane([[0.0, 0.0]])), mentions=("model", "lane 1", "N>=2"),
             finding=F_BARE),
        Case(C, "intersection_2000km_wide_is_coarsened", _wide_union, expect="safe", check=_ring_ok,
             finding=F_BIG),
    ]
    build = lambda tmp: _write(tmp, STARNBERG.read_bytes(), "starnberg.xml")   # noqa: E731
    out += fuzz_cases(C, "fuzz_starnberg", build, _load, lambda r, ref: whole_map(r), seed=61, n_flips=3,
                      n_truncations=1, needs=(STARNBERG,))
    out += digit_fuzz_cases(C, "digits_starnberg", STARNBERG, build, _load, lambda r, ref: whole_map(r), seed=62)
    return out
