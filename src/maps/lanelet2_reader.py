"""Read a Lanelet2 OSM-XML map into an HDMap (thesis 4.3.1, HD map model; BEV labels of 4.3.2).

Parsing, projection and routing use the lanelet2 library:
- ``lanelet2.io.loadRobust`` with a ``UtmProjector`` whose origin is the file's first node (or a
  given lat/lon), so lanelet2's x/y are UTM minus the origin's UTM coordinates, exactly the
  HDMap/SDMap local frame; problems lanelet2 reports (dangling references, missing bounds) are
  raised as MapFormatError naming the file and the element;
- German traffic rules for vehicles decide which lanelets are vehicle lanes (``canPass`` in at
  least one direction: this keeps ``road``/``highway`` lanelets and drops bicycle lanes, walkways,
  crosswalks, rails and shared paths tagged for bicycles and pedestrians only);
- the routing graph (same rules) gives successors and predecessors.

A lanelet drivable both ways (``one_way=no``) becomes two HDLanes on the same surface: ``id`` in
the lanelet's direction and ``-id`` inverted, each the other's ``twin``. Lateral neighbours are
lanes sharing a boundary linestring (Lanelet2's own adjacency rule); whether a lane change is
allowed does not matter for the map's geometry. Boundary kinds from the linestring ``type``:
painted lines (line_thin, line_thick, bike/pedestrian/zebra markings, zig-zag) -> 'lane_line';
physical edges (curbstone, road_border, guard_rail, wall, fence, keepout) -> 'road_border';
'virtual' or untyped -> 'virtual'.

Bad values (ARCHITECTURE.md "Errors and safety"): a file that is not well-formed XML (bad bytes,
unknown encoding), a node whose lat/lon is not a number in range (lanelet2 itself would read
'abc' as 0), and lane points that project to non-finite coordinates or beyond
``src.maps.sd_map.MAX_ABS_COORD_M`` raise MapFormatError naming the file, the lanelet, the
boundary or the node.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from src.maps.errors import MapFormatError, check_map_file
from src.maps.hd_map import LANE_LINE, ROAD_BORDER, VIRTUAL, HDLane, HDMap
from src.maps.hd_structure import assemble_hd_map
from src.maps.sd_map import MAX_ABS_COORD_M
from src.geometry.utm import lonlat_to_utm

PAINTED = frozenset({"line_thin", "line_thick", "bike_marking", "pedestrian_marking", "zebra_marking",
                     "zig-zag", "stop_line"})
PHYSICAL = frozenset({"curbstone", "road_border", "guard_rail", "wall", "fence", "keepout", "rail"})


def boundary_kind(ls_type: str | None) -> str:
    if ls_type in PAINTED:
        return LANE_LINE
    if ls_type in PHYSICAL:
        return ROAD_BORDER
    return VIRTUAL


def _attr(primitive, key: str, default=None):
    """A lanelet2 attribute value or ``default`` (AttributeMap has no .get)."""
    return primitive.attributes[key] if key in primitive.attributes else default  # noqa: SIM401


def first_node_latlon(path: Path) -> tuple[float, float]:
    """(lat, lon) of the first <node> of an OSM XML file, read without parsing the rest."""
    try:
        for _, el in ET.iterparse(str(path), events=("start",)):
            if el.tag == "node":
                return _node_latlon(el, path)
            if el.tag not in ("osm", "bounds", "node"):
                break
    except (ET.ParseError, LookupError, OSError) as exc:   # LookupError: unknown encoding
        raise MapFormatError(f"{path}: not an OSM XML file with node lat/lon ({exc})") from exc
    raise MapFormatError(f"{path}: no <node lat=.. lon=..> before other elements (expected Lanelet2 OSM-XML)")


def _node_latlon(el, path: Path) -> tuple[float, float]:
    """A <node>'s (lat, lon); MapFormatError unless both are numbers in range."""
    try:
        lat, lon = float(el.get("lat")), float(el.get("lon"))
    except (TypeError, ValueError):
        lat = lon = float("nan")
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):   # also refuses NaN
        raise MapFormatError(f"{path}: node {el.get('id')} lat={el.get('lat')!r} lon={el.get('lon')!r}; "
                             "expected numbers, lat in [-90, 90] and lon in [-180, 180]")
    return lat, lon


def check_nodes(path: Path) -> tuple[float, float]:
    """Check every <node> of an OSM XML file (lanelet2's parser reads a lat/lon that is not a number
    as 0, a point thousands of km away) and return the first one's (lat, lon)."""
    first = None
    try:
        for _, el in ET.iterparse(str(path), events=("end",)):
            if el.tag == "node":
                latlon = _node_latlon(el, path)
                first = first or latlon
            if el.tag in ("node", "way", "relation"):
                el.clear()
    except (ET.ParseError, LookupError, OSError) as exc:   # LookupError: unknown encoding
        raise MapFormatError(f"{path}: not a readable Lanelet2 OSM-XML map (not well-formed XML: {exc})") from exc
    if first is None:
        raise MapFormatError(f"{path}: no <node lat=.. lon=..> (expected Lanelet2 OSM-XML)")
    return first


def read_lanelet2(path, origin_latlon: tuple[float, float] | None = None, name: str = "") -> HDMap:
    """Load the vehicle lanes of a Lanelet2 map into an HDMap in the local UTM frame."""
    import lanelet2
    from lanelet2.io import Origin
    from lanelet2.projection import UtmProjector

    path = Path(path)
    check_map_file(path, "a Lanelet2 .osm map")
    first = check_nodes(path)
    lat0, lon0 = origin_latlon if origin_latlon is not None else first
    try:
        lmap, errors = lanelet2.io.loadRobust(str(path), UtmProjector(Origin(lat0, lon0)))
    except Exception as exc:   # lanelet2 raises its own exception types with the parser's message
        raise MapFormatError(f"{path}: not a readable Lanelet2 OSM-XML map ({exc})") from exc
    if len(lmap.laneletLayer) == 0:
        raise MapFormatError(f"{path}: no lanelet relations, not a Lanelet2 map (expected OSM-XML with "
                             "relations tagged type=lanelet)")
    if errors:
        shown = "; ".join(" ".join(str(e).split()) for e in errors[:5])
        raise MapFormatError(f"{path}: {len(errors)} Lanelet2 error(s): {shown}")

    rules = lanelet2.traffic_rules.create(lanelet2.traffic_rules.Locations.Germany,
                                          lanelet2.traffic_rules.Participants.Vehicle)
    graph = lanelet2.routing.RoutingGraph(lmap, rules)

    def key(ll) -> int:
        return -ll.id if ll.inverted() else ll.id

    directed = {}   # our id -> ConstLanelet in its driving direction
    for ll in lmap.laneletLayer:
        for d in (ll, ll.invert()):
            if rules.canPass(d):
                directed[key(d)] = d
    if not directed:
        raise MapFormatError(f"{path}: no lanelet is drivable by vehicles under German traffic rules")

    def pts(ls, lanelet_id: int) -> np.ndarray:
        out = np.array([[p.x, p.y] for p in ls], dtype=float)
        bad = ~np.isfinite(out).all(axis=1) | (np.abs(np.nan_to_num(out, nan=np.inf)) > MAX_ABS_COORD_M).any(axis=1)
        if bad.any():
            p = ls[int(np.argmax(bad))]
            raise MapFormatError(f"{path}: lanelet {lanelet_id} bound {ls.id} node {p.id} projects to "
                                 f"({p.x:.6g}, {p.y:.6g}) m; expected finite local coordinates within "
                                 f"+-{MAX_ABS_COORD_M:g} m (node lat/lon out of range?)")
        return out

    geom = {}
    by_ls: dict[int, list[tuple[int, str]]] = {}   # linestring id -> (lane, side)
    for k, d in directed.items():
        lb, rb = d.leftBound, d.rightBound   # already swapped and reversed for inverted lanelets
        for ls, side in ((lb, "left"), (rb, "right")):
            if len(ls) < 2:
                raise MapFormatError(f"{path}: lanelet {abs(k)} {side} bound {ls.id} has {len(ls)} point(s); "
                                     "expected >= 2")
            by_ls.setdefault(ls.id, []).append((k, side))
        geom[k] = (pts(lb, abs(k)), pts(rb, abs(k)), lb.id, rb.id,
                   boundary_kind(_attr(lb, "type")), boundary_kind(_attr(rb, "type")))

    def neighbour(k: int, ls_id: int, side: str) -> tuple[int | None, bool]:
        """The lane across boundary ``ls_id``: same direction when it is that lane's other-side
        bound run the same way, opposite when it is its same-side bound run backwards. A
        same-side bound run the same way is an overlapping sibling (a branch), not a neighbour."""
        same, opposite = None, None
        other_side = "right" if side == "left" else "left"
        mine = geom[k][0] if side == "left" else geom[k][1]
        for j, s in by_ls[ls_id]:
            if j == k or j == -k:
                continue
            theirs = geom[j][0] if s == "left" else geom[j][1]
            forward = np.allclose(theirs[0], mine[0])
            if s == other_side and forward and same is None:
                same = j
            elif s == side and not forward and opposite is None:
                opposite = j
        return (same, False) if same is not None else (opposite, opposite is not None)

    lanes = {}
    for k, d in directed.items():
        left, right, lid, rid, lkind, rkind = geom[k]
        ln, lopp = neighbour(k, lid, "left")
        rn, ropp = neighbour(k, rid, "right")
        succ = tuple(sorted({key(x) for x in graph.following(d, False)} & directed.keys()))
        pred = tuple(sorted({key(x) for x in graph.previous(d, False)} & directed.keys()))
        lanes[k] = HDLane(id=k, left=left, right=right, left_kind=lkind, right_kind=rkind, successors=succ,
                          predecessors=pred, left_neighbour=ln, right_neighbour=rn, left_neighbour_opposite=lopp,
                          right_neighbour_opposite=ropp, twin=-k if -k in directed else None,
                          subtype=_attr(d, "subtype", ""))
    e, n, epsg = lonlat_to_utm(lon0, lat0)
    return assemble_hd_map(lanes, epsg=epsg, origin=np.array([float(e), float(n)]), source=str(path),
                           name=name or path.stem)
