"""Read the lanelet network of a CommonRoad XML scenario (2018b / 2020a) into an HDMap (thesis 4.3.1).

Parsed with xml.etree: the network is a flat list of ``<lanelet>`` elements, and the
commonroad-io package would add a heavy dependency tree (shapely, commonroad-drivability-checker
pins, matplotlib) for what is a few dozen lines of XML reading; it also rejects files its own
version does not match, while we accept both format versions in data/real/.

Per lanelet: ``leftBound`` / ``rightBound`` point lists (x, y; z ignored) in driving direction,
``predecessor`` / ``successor`` refs, ``adjacentLeft`` / ``adjacentRight`` refs with
``drivingDir`` same|opposite, ``laneletType`` (2020a; sidewalk, crosswalk and bicycle lanes are
not vehicle lanes and are dropped together with references to them). Boundary kinds from each
bound's ``lineMarking``: a painted marking (dashed, solid, broad_*) is a 'lane_line' where a
neighbour lies on that side and the 'road_border' otherwise. A boundary shared with a neighbour
whose marking is no_marking / unknown / absent follows ``unmarked_shared_boundary``: 'lane_line'
by default, because the scenarios converted from OpenStreetMap (Anglet, Starnberg) and the 2018b
ones (A9) carry no marking information at all: the converter writes no_marking for every bound,
and on the real roads two adjacent drivable lanes are separated by paint (a dashed lane or centre
line); 'virtual' reads the files literally. Unmarked bounds without a neighbour are 'road_border'.
Lanes inside intersections are never painted: HDMap.lane_lines() leaves them out.

Geo-reference: ``location/geoTransformation/geoReferenceSurface`` (a proj string) when present;
the file's x, y plus x/yTranslation are coordinates of that projection. Otherwise a valid
``gpsLatitude``/``gpsLongitude`` (scenarios converted from OSM put the local origin at that
point, to within the projection difference: about 1 degree of rotation, so metres over a km)
gives epsg and origin. Placeholders (999 / -999, as in DEU_Starnberg) or no location (2018b)
give epsg = 0: the coordinates stay the file's own.

Bad values (ARCHITECTURE.md "Errors and safety"): a point coordinate or translation that is not
finite or lies beyond ``src.maps.sd_map.MAX_ABS_COORD_M`` (a metric map's coordinates cannot be
1e300 m), and a file that is not well-formed XML (bad bytes, unknown encoding, a directory), raise
MapFormatError naming the file, the lanelet and the element.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from src.maps.errors import MapFormatError, check_map_file
from src.maps.hd_map import LANE_LINE, ROAD_BORDER, VIRTUAL, HDLane, HDMap
from src.maps.hd_structure import assemble_hd_map
from src.maps.sd_map import MAX_ABS_COORD_M
from src.geometry.utm import lonlat_to_utm, utm_epsg

NON_VEHICLE = frozenset({"sidewalk", "crosswalk", "bicycleLane"})
PAINTED = frozenset({"dashed", "solid", "broad_dashed", "broad_solid"})


def _float(el, tag: str, where: str) -> float:
    """A point coordinate: finite and within +-MAX_ABS_COORD_M (module doc, bad values)."""
    child = el.find(tag)
    try:
        value = float(child.text)
    except (AttributeError, TypeError, ValueError):
        raise MapFormatError(f"{where}: <{tag}> missing or not a number (expected a float)") from None
    if not (np.isfinite(value) and abs(value) <= MAX_ABS_COORD_M):
        raise MapFormatError(f"{where}: <{tag}>{child.text.strip()}</{tag}>; expected a finite coordinate within "
                             f"+-{MAX_ABS_COORD_M:g} m")
    return value


def _bound(lanelet, side: str, path: Path, lid: int) -> tuple[np.ndarray, str | None]:
    el = lanelet.find(f"{side}Bound")
    where = f"{path}: lanelet {lid} {side}Bound"
    if el is None:
        raise MapFormatError(f"{where} missing (expected <{side}Bound> with >= 2 <point><x/><y/></point>)")
    pts = np.array([[_float(p, "x", f"{where} point {i}"), _float(p, "y", f"{where} point {i}")]
                    for i, p in enumerate(el.findall("point"))], dtype=float).reshape(-1, 2)
    if len(pts) < 2:
        raise MapFormatError(f"{where} has {len(pts)} point(s); expected >= 2")
    marking = el.findtext("lineMarking")
    return pts, marking.strip() if marking else None


def _kind(marking: str | None, has_neighbour: bool, unmarked_shared: str) -> str:
    if marking in PAINTED:
        return LANE_LINE if has_neighbour else ROAD_BORDER
    return unmarked_shared if has_neighbour else ROAD_BORDER


def _ref(el, path: Path, lid: int, what: str) -> int:
    try:
        return int(el.get("ref"))
    except (TypeError, ValueError):
        raise MapFormatError(f"{path}: lanelet {lid} <{what}> ref={el.get('ref')!r}; expected an integer id") from None


def _translation(geo, tag: str, path: Path) -> float:
    text = geo.findtext(tag)
    try:
        value = float(text or 0.0)
    except ValueError:
        value = float("nan")
    if not (np.isfinite(value) and abs(value) <= MAX_ABS_COORD_M):
        raise MapFormatError(f"{path}: location/geoTransformation/{tag} = {text!r}; expected a finite offset "
                             f"within +-{MAX_ABS_COORD_M:g} m")
    return value


def _georeference(root, path: Path) -> tuple[int, np.ndarray, callable]:
    """(epsg, origin, to_local) where to_local maps file x, y arrays to the HDMap frame."""
    loc = root.find("location")
    identity = lambda xy: xy
    if loc is None:
        return 0, np.zeros(2), identity
    geo = loc.find("geoTransformation")
    surface = geo.findtext("geoReferenceSurface") if geo is not None else None
    if surface and surface.strip():
        from pyproj import CRS, Transformer
        try:
            crs = CRS.from_user_input(surface.strip())
        except Exception as exc:
            raise MapFormatError(f"{path}: location/geoTransformation/geoReferenceSurface {surface!r} is not a "
                                 f"proj string or EPSG code ({exc})") from exc
        tx, ty = (_translation(geo, t, path) for t in ("xTranslation", "yTranslation"))
        to_ll = Transformer.from_crs(crs, "EPSG:4326", always_xy=True)
        lon0, lat0 = to_ll.transform(tx, ty)
        if not (np.isfinite(lon0) and np.isfinite(lat0) and abs(lat0) <= 84.0):   # UTM covers 80 S .. 84 N
            raise MapFormatError(f"{path}: location/geoTransformation: the translation ({tx:g}, {ty:g}) in "
                                 f"{surface.strip()!r} is lon {lon0:g}, lat {lat0:g}; expected a place UTM covers")
        epsg = utm_epsg(lon0, lat0)
        e0, n0, _ = lonlat_to_utm(lon0, lat0, epsg)
        origin = np.array([float(e0), float(n0)])
        to_utm = Transformer.from_crs(crs, f"EPSG:{epsg}", always_xy=True)

        def to_local(xy):
            e, n = to_utm.transform(xy[:, 0] + tx, xy[:, 1] + ty)
            return np.stack([np.asarray(e), np.asarray(n)], axis=1) - origin
        return epsg, origin, to_local
    try:
        lat = float(loc.findtext("gpsLatitude"))
        lon = float(loc.findtext("gpsLongitude"))
    except (TypeError, ValueError):
        return 0, np.zeros(2), identity
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0) or loc.findtext("geoNameId", "").strip() == "-999":
        return 0, np.zeros(2), identity
    e0, n0, epsg = lonlat_to_utm(lon, lat)
    return epsg, np.array([float(e0), float(n0)]), identity


def read_commonroad(path, name: str = "", unmarked_shared_boundary: str = LANE_LINE) -> HDMap:
    """Load a CommonRoad scenario's vehicle lanelets into an HDMap (``unmarked_shared_boundary``:
    the kind of an unmarked boundary between two lanes, 'lane_line' or 'virtual'; module doc)."""
    path = Path(path)
    if unmarked_shared_boundary not in (LANE_LINE, VIRTUAL):
        raise ValueError(f"unmarked_shared_boundary={unmarked_shared_boundary!r}; expected 'lane_line' or 'virtual'")
    check_map_file(path, "a CommonRoad .xml scenario")
    try:
        root = ET.parse(str(path)).getroot()
    except (ET.ParseError, LookupError, ValueError, OSError) as exc:   # LookupError: unknown encoding
        raise MapFormatError(f"{path}: not well-formed XML ({exc}); expected a CommonRoad scenario") from exc
    if root.tag != "commonRoad":
        raise MapFormatError(f"{path}: root element <{root.tag}>; expected <commonRoad>")
    elements = root.findall("lanelet")
    if not elements:
        raise MapFormatError(f"{path}: no <lanelet> elements (expected a CommonRoad lanelet network)")
    epsg, origin, to_local = _georeference(root, path)

    raw, dropped = {}, set()
    for el in elements:
        try:
            lid = int(el.get("id"))
        except (TypeError, ValueError):
            raise MapFormatError(f"{path}: <lanelet id={el.get('id')!r}>; expected an integer id") from None
        if lid in raw or lid in dropped:
            raise MapFormatError(f"{path}: lanelet {lid} defined twice")
        types = {t.text.strip() for t in el.findall("laneletType") if t.text}
        if types and types <= NON_VEHICLE:
            dropped.add(lid)
            continue
        left, lmark = _bound(el, "left", path, lid)
        right, rmark = _bound(el, "right", path, lid)
        adj = {}
        for side in ("Left", "Right"):
            a = el.find(f"adjacent{side}")
            if a is not None:
                d = a.get("drivingDir", "same")
                if d not in ("same", "opposite"):
                    raise MapFormatError(f"{path}: lanelet {lid} adjacent{side} drivingDir={d!r}; "
                                         "expected 'same' or 'opposite'")
                adj[side] = (_ref(a, path, lid, f"adjacent{side}"), d == "opposite")
        raw[lid] = {"left": _local(to_local, left, path, lid, "left"), "right": _local(to_local, right, path, lid, "right"),
                    "lmark": lmark, "rmark": rmark, "adj": adj,
                    "succ": [_ref(s, path, lid, "successor") for s in el.findall("successor")],
                    "pred": [_ref(p, path, lid, "predecessor") for p in el.findall("predecessor")],
                    "subtype": ",".join(sorted(types))}

    known = raw.keys() | dropped
    lanes = {}
    for lid, r in raw.items():
        for what, ref in [("successor", x) for x in r["succ"]] + [("predecessor", x) for x in r["pred"]] + \
                [(f"adjacent{s}", a[0]) for s, a in r["adj"].items()]:
            if ref not in known:
                raise MapFormatError(f"{path}: lanelet {lid} {what} ref {ref} does not exist in the file")
        keep = lambda refs: tuple(sorted({x for x in refs if x in raw}))
        ln, lopp = r["adj"].get("Left", (None, False))
        rn, ropp = r["adj"].get("Right", (None, False))
        ln = ln if ln in raw else None
        rn = rn if rn in raw else None
        lanes[lid] = HDLane(id=lid, left=r["left"], right=r["right"], left_kind=_kind(r["lmark"], ln is not None, unmarked_shared_boundary),
                            right_kind=_kind(r["rmark"], rn is not None, unmarked_shared_boundary), successors=keep(r["succ"]),
                            predecessors=keep(r["pred"]), left_neighbour=ln, right_neighbour=rn,
                            left_neighbour_opposite=bool(lopp and ln is not None),
                            right_neighbour_opposite=bool(ropp and rn is not None), subtype=r["subtype"])
    # CommonRoad stores each relation on one side only in some files; make them symmetric
    lanes = _symmetric_links(lanes)
    return assemble_hd_map(lanes, epsg=epsg, origin=origin, source=str(path), name=name or path.stem)


def _local(to_local, xy: np.ndarray, path: Path, lid: int, side: str) -> np.ndarray:
    """File coordinates in the HDMap frame; MapFormatError when the projection leaves them
    non-finite or beyond MAX_ABS_COORD_M (a point the geo-reference cannot place)."""
    out = np.asarray(to_local(xy), dtype=float)
    bad = ~np.isfinite(out).all(axis=1) | (np.abs(np.nan_to_num(out, nan=np.inf)) > MAX_ABS_COORD_M).any(axis=1)
    if bad.any():
        i = int(np.argmax(bad))
        raise MapFormatError(f"{path}: lanelet {lid} {side}Bound point {i}: the geo-reference puts it at "
                             f"{out[i].tolist()}; expected finite local coordinates within +-{MAX_ABS_COORD_M:g} m")
    return out


def _symmetric_links(lanes: dict[int, HDLane]) -> dict[int, HDLane]:
    from dataclasses import replace
    succ = {k: set(v.successors) for k, v in lanes.items()}
    pred = {k: set(v.predecessors) for k, v in lanes.items()}
    for k, v in lanes.items():
        for s in v.successors:
            pred[s].add(k)
        for p in v.predecessors:
            succ[p].add(k)
    return {k: replace(v, successors=tuple(sorted(succ[k])), predecessors=tuple(sorted(pred[k])))
            for k, v in lanes.items()}


def load_hd_map(path, **kwargs) -> HDMap:
    """Any HD map file, reader chosen by content (Lanelet2 or CommonRoad): src.maps.hd_loader."""
    from src.maps.hd_loader import load_hd_map as load

    return load(path, **kwargs)
