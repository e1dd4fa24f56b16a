"""Export the HD map model M_HD = {M_SD, Theta} (thesis 4.3.1) as a Lanelet2 OSM map (beyond the
thesis: the online HD map for Autoware-style stacks).

Any Theta (the MapLite prior, a posterior of src.runtime.maplite2.hdmap.estimator, a fit) is rendered by
src.runtime.maplite2.hdmap.render and written as:
- road lanelets, one per lane of each segment (SD edge, direction): the edge's boundaries right to
  left (right border, lane lines, left border, from port to port) bound its lanes; lanes u -> v
  are the ``lanes_forward`` rightmost, lanes v -> u use the remaining boundaries inverted, so the
  two directions share the centre line. Borders: ``type=road_border``; lane lines:
  ``type=line_thin`` with ``subtype=dashed`` between lanes of one direction, ``solid`` between
  the directions. Lanelets: ``subtype=road``, ``location=urban``, ``one_way=yes``, plus
  ``maplite_edge`` / ``maplite_dir`` / ``maplite_lane`` naming the segment and lane;
- intersection lanelets at each intersection node from every entry lane of a port to every exit
  lane of every other port (``type=virtual`` bounds: nothing is painted across a junction),
  tagged ``turn_direction`` straight / left / right (heading change within +-``STRAIGHT_DEG``)
  and ``maplite_node``. Geometry (ours): a cubic Bezier centre curve tangent to the two lanes,
  the bounds offset from it by the lane half widths (blended from entry to exit) and corrected
  linearly so that they end exactly on the lanes' end points. Lanes end and start on shared
  points, so the Lanelet2 routing graph links them (its ``follows`` test compares the bounds'
  end points). An SD edge whose ports pass each other has no extent and no lanes (as in
  ``render``); the intersections at its two ends are connected as one (``intersection_groups``);
- joints (SD nodes of degree 2, section transitions): the two edges' boundary end points become
  shared points at their mean position, the boundaries aligned from the boundary between the two
  driving directions outwards (ours); a lane with no partner on the other side starts or ends
  there (a lane gained or dropped, reached by a lane change across the dashed line).

Lanelet2's OSM format cannot store which bound of a lanelet is inverted: its loader re-derives it
(``geometry::align``: the right bound's middle point must lie right of the left bound and vice
versa). A lanelet whose bounds fold (e.g. a posterior whose ports overlap the knots of a short
edge) would be turned around on load and lose its routing links. The export therefore reads its
own file back; a lanelet lanelet2 re-orients is rebuilt between the same (shared) end points with
simpler bounds (a road lane: its own straight bounds; a connector: one Bezier per bound, then
straight ones) until lanelet2 keeps it (``Lanelet2Export.rebuilt``); one still re-oriented with
the last fallback is reported in ``reoriented`` and the warnings (its bounds cross).

Geo-reference, mirroring src.maps.lanelet2_reader: the reader takes the file's first node as
the origin of a ``UtmProjector``, so node 1 of the export is a point at local (0, 0) (tagged
``maplite=origin``) and every point is projected with ``UtmProjector(Origin(lat0, lon0))`` where
(lat0, lon0) is the SD map's ``origin`` (UTM metres in zone ``epsg``). Reading the export back
gives the SD map's local frame and origin again. An SD map with no geo-reference (``epsg`` 0) is
placed at ``origin_latlon`` (default ``NOMINAL_ORIGIN_LATLON``, reported as a warning).

The file is written to a temporary name in the target folder, read back, and renamed, so a
failed export leaves no half-written map. lanelet2 is imported inside the functions: importing
src.runtime does not need it.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.cluster.hierarchy import DisjointSet

from src.geometry.polyline import rot90, unit
from src.geometry.utm import utm_epsg, utm_to_lonlat
from src.runtime.maplite2.hdmap.model import TYPES, HDMapModel, HDModelError
from src.runtime.maplite2.hdmap.render import render
from src.utils.atomic import publish
from src.utils.errors import MapliteError

STRAIGHT_DEG = 30.0                    # ours: heading change below which a connector is "straight"
BEZIER_HANDLE = 0.4                    # ours: Bezier handle length / chord (0.39 ~ a quarter circle)
CONNECTOR_STEP_M = 1.0                 # ours: point spacing along intersection lanelet bounds
NOMINAL_ORIGIN_LATLON = (49.0, 9.0)    # ours: where an SD map without geo-reference is placed (UTM 32N)
UNIT_EPS = 1e-9                        # ours: a direction shorter than this is kept as it is (not normalised)

LANELET_TAGS = {"type": "lanelet", "subtype": "road", "location": "urban", "one_way": "yes"}


class Lanelet2ExportError(MapliteError, ValueError):
    """An export that cannot be written: names the parameter, file or field and the expected form."""


@dataclass
class Lanelet2Export:
    path: Path
    origin_latlon: tuple[float, float]
    epsg: int
    lanes: dict[tuple[int, int, int], int] = field(default_factory=dict)      # (edge, dir, lane) -> lanelet id
    connectors: dict[tuple[int, int], int] = field(default_factory=dict)      # (entry, exit lanelet) -> id
    connector_node: dict[int, int] = field(default_factory=dict)              # connector id -> SD node
    joints_merged: int = 0
    rebuilt: list[int] = field(default_factory=list)        # lanelets rebuilt with fallback bounds
    reoriented: list[int] = field(default_factory=list)     # lanelets lanelet2 still turns around on load
    warnings: list[str] = field(default_factory=list)

    @property
    def n_lanelets(self) -> int:
        return len(self.lanes) + len(self.connectors)


# ---- input checks --------------------------------------------------------------------------
def describe_parameter(model: HDMapModel, i: int) -> str:
    """'rb of SD edge 3, knot 7' / 'port_a of port 2 (SD node 5, edge 1)' for flat index ``i``."""
    t = TYPES[model.ptype[i]]
    if model.p_port[i] >= 0:
        p = model.ports[model.p_port[i]]
        return f"{t} of port {p.index} (SD node {p.node}, edge {p.edge})"
    line = f", line {model.p_line[i]}" if model.p_line[i] >= 0 else ""
    return f"{t} of SD edge {model.p_edge[i]}, knot {model.p_knot[i]}{line}"


def _check_theta(model: HDMapModel, theta) -> np.ndarray:
    t = np.asarray(model.mean if theta is None else theta, float)
    if t.shape != (model.n_params,):
        raise Lanelet2ExportError(f"theta: shape {t.shape}; expected ({model.n_params},), one value per parameter")
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        i = int(bad[0])
        raise Lanelet2ExportError(f"theta[{i}] ({describe_parameter(model, i)}) is {t[i]}; expected a finite value "
                                  f"({bad.size} non-finite parameter(s) in all)")
    return t


def _check_path(path) -> Path:
    path = Path(path)
    if path.suffix != ".osm":
        raise Lanelet2ExportError(f"{path}: expected a .osm file name (lanelet2 picks its writer by extension)")
    if not path.parent.is_dir():
        raise Lanelet2ExportError(f"{path}: folder {path.parent} does not exist; expected an existing output folder")
    if path.is_dir():
        raise Lanelet2ExportError(f"{path}: is a folder; expected a file name")
    return path


def _georef(model: HDMapModel, origin_latlon) -> tuple[tuple[float, float], int, list[str]]:
    sd = model.sd
    if sd.epsg:
        if origin_latlon is not None:
            raise Lanelet2ExportError(f"origin_latlon: {origin_latlon}; the SD map is geo-referenced "
                                      f"(EPSG:{sd.epsg}, origin {sd.origin.tolist()}), leave origin_latlon None")
        lon, lat = utm_to_lonlat(sd.origin[0], sd.origin[1], sd.epsg)
        lat0, lon0 = float(lat), float(lon)
        if utm_epsg(lon0, lat0) != sd.epsg:
            raise Lanelet2ExportError(f"SD map origin {sd.origin.tolist()} (EPSG:{sd.epsg}) lies at lon {lon0:.4f}, "
                                      f"lat {lat0:.4f}, outside its UTM zone; lanelet2's UtmProjector would use "
                                      f"EPSG:{utm_epsg(lon0, lat0)}")
        return (lat0, lon0), int(sd.epsg), []
    ll = NOMINAL_ORIGIN_LATLON if origin_latlon is None else tuple(map(float, origin_latlon))
    if len(ll) != 2 or not np.all(np.isfinite(ll)) or not (-80 <= ll[0] <= 84 and -180 <= ll[1] <= 180):
        raise Lanelet2ExportError(f"origin_latlon: {origin_latlon}; expected finite (lat, lon) in degrees")
    warn = [] if origin_latlon is not None else [
        f"{sd.source or 'SD map'}: no geo-reference (epsg 0); placed at the nominal origin lat/lon {ll}"]
    return ll, utm_epsg(ll[1], ll[0]), warn


# ---- geometry (numpy only) -----------------------------------------------------------------
def edge_boundaries(model: HDMapModel, theta: np.ndarray) -> dict[int, list[np.ndarray]]:
    """Per rendered SD edge: its boundaries right to left in the u -> v frame (right border, lane
    lines, left border), each from the u end to the v end, exactly as ``render`` draws them."""
    rm = render(model, theta)
    lines = dict(zip(rm.lane_line_ids, rm.lane_lines))
    out = {}
    for i, eid in enumerate(rm.road_edges):
        ek = model.edges[eid]
        out[eid] = [rm.borders[2 * i]] + [lines[(eid, j)] for j in range(ek.n_lines)] + [rm.borders[2 * i + 1]]
    return out


def turn_direction(d_in: np.ndarray, d_out: np.ndarray) -> str:
    ang = np.degrees(np.arctan2(d_in[0] * d_out[1] - d_in[1] * d_out[0], d_in @ d_out))
    if abs(ang) <= STRAIGHT_DEG:
        return "straight"
    return "left" if ang > 0 else "right"


def _bezier(p0, t0, p3, t3, n: int):
    """Cubic Bezier from p0 (tangent t0) to p3 (tangent t3): (n, 2) points and (n, 2) derivatives."""
    h = BEZIER_HANDLE * float(np.linalg.norm(p3 - p0))
    c1, c2 = p0 + h * t0, p3 - h * t3
    u = np.linspace(0.0, 1.0, n)[:, None]
    pts = (1 - u) ** 3 * p0 + 3 * (1 - u) ** 2 * u * c1 + 3 * (1 - u) * u ** 2 * c2 + u ** 3 * p3
    der = 3 * (1 - u) ** 2 * (c1 - p0) + 6 * (1 - u) * u * (c2 - c1) + 3 * u ** 2 * (p3 - c2)
    return pts, der


CONNECTOR_SHAPES = ("offset", "bezier", "straight")


def connector_bounds(a_left, a_right, d_in, b_left, b_right, d_out, shape: str = "offset"):
    """(left, right) bounds (N, 2) of an intersection lanelet from an entry lane's end points
    (a_left, a_right; heading d_in) to an exit lane's start points (b_left, b_right; d_out).
    ``offset``: both bounds offset from one Bezier centre curve (module doc); ``bezier``: one
    Bezier per bound; ``straight``: the two end points only (the fallbacks of a folded lanelet)."""
    a_left, a_right, b_left, b_right = (np.asarray(p, float) for p in (a_left, a_right, b_left, b_right))
    if shape == "straight":
        return np.stack([a_left, b_left]), np.stack([a_right, b_right])
    a_c, b_c = 0.5 * (a_left + a_right), 0.5 * (b_left + b_right)
    n = int(np.clip(np.ceil(np.linalg.norm(b_c - a_c) / CONNECTOR_STEP_M), 4, 40)) + 1
    if shape == "bezier":
        return _bezier(a_left, d_in, b_left, d_out, n)[0], _bezier(a_right, d_in, b_right, d_out, n)[0]
    if shape != "offset":
        raise ValueError(f"shape: {shape!r}; expected one of {CONNECTOR_SHAPES}")
    centre, deriv = _bezier(a_c, d_in, b_c, d_out, n)
    normal = rot90(unit(deriv, UNIT_EPS))
    normal[0], normal[-1] = rot90(unit(d_in, UNIT_EPS)), rot90(unit(d_out, UNIT_EPS))
    u = np.linspace(0.0, 1.0, n)[:, None]
    out = []
    for p0, p1 in ((a_left, b_left), (a_right, b_right)):
        w0, w1 = (p0 - a_c) @ normal[0], (p1 - b_c) @ normal[-1]     # signed half widths
        side = centre + ((1 - u) * w0 + u * w1) * normal
        side += (1 - u) * (p0 - side[0]) + u * (p1 - side[-1])       # end exactly on the lanes' points
        out.append(side)
    return out[0], out[1]


def intersection_groups(model: HDMapModel, skipped: set[int]) -> dict[int, list[int]]:
    """Ports to connect, per intersection: an edge with no extent (its two ports pass each other)
    joins the intersections at its ends into one, whose ports are theirs less that edge's, so
    routes still pass through the two (ours). Keyed by the group's smallest SD node id."""
    joined = DisjointSet(model.intersections)
    for eid in skipped:
        e = model.sd.edges[eid]
        if e.u in joined and e.v in joined:
            joined.merge(e.u, e.v)
    groups: dict[int, list[int]] = {}
    for node in sorted(model.intersections):
        key = min(joined.subset(node))
        groups.setdefault(key, []).extend(i for i in model.intersections[node] if model.ports[i].edge not in skipped)
    return groups


def _walk_order(model: HDMapModel, eid: int, node: int) -> tuple[list[int], int]:
    """Boundary indices of edge ``eid`` right to left looking away from ``node`` (into the edge) and
    the number of lanes driving away from ``node`` on it."""
    e = model.sd.edges[eid]
    f, b = model.lane_counts[eid]
    if e.u == node:
        return list(range(f + b + 1)), f
    return list(range(f + b, -1, -1)), b


def _joint_merges(model: HDMapModel, bounds: dict[int, list[np.ndarray]]) -> list[list[tuple[int, int, int]]]:
    """Groups of (edge, boundary, end 0|1) end points to merge at each joint (module doc)."""
    merges = []
    for node, deg in model.degree.items():
        if deg != 2:
            continue
        inc = [e.id for e in model.sd.edges if node in (e.u, e.v)]
        if len(inc) != 2 or any(i not in bounds for i in inc):
            continue
        a, b = inc
        # walking from edge a through the node into edge b: a's order looking into a, reversed,
        # is a's right-to-left in the walk direction
        order_a, away_a = _walk_order(model, a, node)
        order_b, away_b = _walk_order(model, b, node)
        into_a = sum(model.lane_counts[a]) - away_a             # lanes of a driving into the node
        end_a = 0 if model.sd.edges[a].u == node else 1
        end_b = 0 if model.sd.edges[b].u == node else 1
        for ka, bi in enumerate(order_a[::-1]):
            kb = ka - into_a + away_b                            # aligned on the directions' divider
            if 0 <= kb < len(order_b):
                merges.append([(a, bi, end_a), (b, order_b[kb], end_b)])
    return merges


# ---- the plan: lanelets as numpy geometry over shared end points ---------------------------
@dataclass
class _Line:
    start: tuple            # key of the shared first / last point
    end: tuple
    inner: np.ndarray       # (M, 2) own interior points
    tags: dict


@dataclass
class _Lane:
    left: tuple[int, bool]  # (line index, inverted)
    right: tuple[int, bool]
    tags: dict
    key: tuple              # ("lane", edge, dir, i) or ("conn", entry key, exit key, node)
    ends: tuple = ()        # connectors: (a_left, a_right, d_in, b_left, b_right, d_out) of connector_bounds
    shape: int = 0          # index into the lane's geometry fallbacks (module doc)


class _Plan:
    def __init__(self):
        self.points: dict[tuple, np.ndarray] = {}
        self.lines: list[_Line] = []
        self.lanes: list[_Lane] = []

    def line(self, start, end, inner, tags) -> int:
        self.lines.append(_Line(start, end, np.asarray(inner, float).reshape(-1, 2), tags))
        return len(self.lines) - 1

    def side(self, ref: tuple[int, bool]) -> tuple[np.ndarray, tuple, tuple]:
        """A lane bound in driving direction: (points, start key, end key)."""
        ln = self.lines[ref[0]]
        pts = np.concatenate([self.points[ln.start][None], ln.inner, self.points[ln.end][None]])
        return (pts[::-1], ln.end, ln.start) if ref[1] else (pts, ln.start, ln.end)

    def heading(self, lane: _Lane, at_end: bool) -> np.ndarray:
        d = []
        for ref in (lane.left, lane.right):
            p = self.side(ref)[0]
            d.append(unit(p[-1] - p[-2], UNIT_EPS) if at_end else unit(p[1] - p[0], UNIT_EPS))
        return unit(d[0] + d[1], UNIT_EPS)


def _plan(model: HDMapModel, bounds: dict[int, list[np.ndarray]]) -> tuple[_Plan, int]:
    plan = _Plan()
    canon: dict[tuple, tuple] = {}
    merges = _joint_merges(model, bounds)
    for group in merges:
        key = ("p", *group[0])
        plan.points[key] = np.mean([bounds[e][k][0 if end == 0 else -1] for e, k, end in group], axis=0)
        for g in group:
            canon[g] = key
    line_of: dict[tuple[int, int], int] = {}
    for eid, bl in bounds.items():
        f, b = model.lane_counts[eid]
        n = f + b
        for k, pts in enumerate(bl):
            ends = []
            for end in (0, 1):
                key = canon.get((eid, k, end), ("p", eid, k, end))
                plan.points.setdefault(key, pts[0 if end == 0 else -1])
                ends.append(key)
            if k in (0, n):
                tags = {"type": "road_border"}
            else:
                tags = {"type": "line_thin", "subtype": "solid" if (k == f and 0 < f < n) else "dashed"}
            line_of[(eid, k)] = plan.line(ends[0], ends[1], pts[1:-1], tags)

    lane_at: dict[tuple[int, int, int], int] = {}
    for eid in bounds:
        f, b = model.lane_counts[eid]
        meta = {"maplite_edge": str(eid)}
        for i in range(f):       # u -> v lane i between boundaries i (right) and i + 1 (left)
            lane_at[(eid, 1, i)] = len(plan.lanes)
            plan.lanes.append(_Lane((line_of[(eid, i + 1)], False), (line_of[(eid, i)], False),
                                    {**LANELET_TAGS, **meta, "maplite_dir": "1", "maplite_lane": str(i)},
                                    ("lane", eid, 1, i)))
        for j in range(b):       # v -> u lane j (from its own right) on the inverted boundaries
            k = f + b - 1 - j
            lane_at[(eid, -1, j)] = len(plan.lanes)
            plan.lanes.append(_Lane((line_of[(eid, k)], True), (line_of[(eid, k + 1)], True),
                                    {**LANELET_TAGS, **meta, "maplite_dir": "-1", "maplite_lane": str(j)},
                                    ("lane", eid, -1, j)))

    skipped = set(model.edges) - set(bounds)
    for node, order in intersection_groups(model, skipped).items():
        entries, exits = [], []
        for pi in order:
            p = model.ports[pi]
            f, b = model.lane_counts[p.edge]
            into = 1 if p.end == 1 else -1          # the direction driving into the node at this end
            entries += [(p.edge, lane_at[(p.edge, into, i)]) for i in range(f if into == 1 else b)]
            exits += [(p.edge, lane_at[(p.edge, -into, i)]) for i in range(b if into == 1 else f)]
        for ea, la in entries:
            A = plan.lanes[la]
            (al, _, al_key), (ar, _, ar_key) = plan.side(A.left), plan.side(A.right)
            d_in = plan.heading(A, True)
            for eb, lb in exits:
                if eb == ea:
                    continue
                Bl = plan.lanes[lb]
                (bl, bl_key, _), (br, br_key, _) = plan.side(Bl.left), plan.side(Bl.right)
                d_out = plan.heading(Bl, False)
                ends = (al[-1], ar[-1], d_in, bl[0], br[0], d_out)
                left, right = connector_bounds(*ends, shape=CONNECTOR_SHAPES[0])
                li = plan.line(al_key, bl_key, left[1:-1], {"type": "virtual"})
                ri = plan.line(ar_key, br_key, right[1:-1], {"type": "virtual"})
                plan.lanes.append(_Lane((li, False), (ri, False),
                                        {**LANELET_TAGS, "turn_direction": turn_direction(d_in, d_out),
                                         "maplite_node": str(node)}, ("conn", A.key, Bl.key, node), ends))
    return plan, len(merges)


def _next_shape(plan: _Plan, idx: int) -> bool:
    """Rebuild lane ``idx`` with its next fallback geometry (end points unchanged): a road lane gets
    its own straight bounds, a connector the next of ``CONNECTOR_SHAPES``. False when none is left."""
    lane = plan.lanes[idx]
    last = len(CONNECTOR_SHAPES) - 1 if lane.key[0] == "conn" else 1
    if lane.shape >= last:
        return False
    lane.shape += 1
    refs = []
    for r, ref in enumerate((lane.left, lane.right)):
        ln = plan.lines[ref[0]]
        if lane.key[0] == "conn":
            inner = connector_bounds(*lane.ends, shape=CONNECTOR_SHAPES[lane.shape])[r][1:-1]
        else:
            inner = np.zeros((0, 2))
        refs.append((plan.line(ln.start, ln.end, inner, dict(ln.tags)), ref[1]))
    lane.left, lane.right = refs
    return True


def _materialize(lanelet2, plan: _Plan):
    """The plan as a LaneletMap (one id counter: Lanelet2 ids are unique across primitives), the
    first point ids of each lanelet's left / right bound, and the lanelet id of each plan lane."""
    core = lanelet2.core
    lmap = core.LaneletMap()
    counter = iter(range(1, 1 << 62))
    lmap.add(core.Point3d(next(counter), 0.0, 0.0, 0.0, core.AttributeMap({"maplite": "origin"})))
    pts = {}
    for key, xy in plan.points.items():
        pts[key] = core.Point3d(next(counter), float(xy[0]), float(xy[1]), 0.0)
    used = {ref[0] for lane in plan.lanes for ref in (lane.left, lane.right)}
    strings = {}
    for i in sorted(used):
        ln = plan.lines[i]
        inner = [core.Point3d(next(counter), float(x), float(y), 0.0) for x, y in ln.inner]
        strings[i] = core.LineString3d(next(counter), [pts[ln.start], *inner, pts[ln.end]], core.AttributeMap(ln.tags))
    starts, ids = {}, []
    for lane in plan.lanes:
        left, right = (strings[r[0]].invert() if r[1] else strings[r[0]] for r in (lane.left, lane.right))
        ll = core.Lanelet(next(counter), left, right, core.AttributeMap(lane.tags))
        lmap.add(ll)
        starts[ll.id] = (left[0].id, right[0].id)
        ids.append(ll.id)
    return lmap, starts, ids


def _errors(errors) -> str:
    return "; ".join(" ".join(str(e).split()) for e in errors[:5])


def export_lanelet2(model: HDMapModel, path, theta=None, origin_latlon=None) -> Lanelet2Export:
    """Write ``model`` at ``theta`` (default its mean) as a Lanelet2 OSM map at ``path`` (module doc)."""
    import lanelet2
    from lanelet2.io import Origin
    from lanelet2.projection import UtmProjector

    theta = _check_theta(model, theta)
    path = _check_path(path)
    ll0, epsg, warnings = _georef(model, origin_latlon)
    try:
        bounds = edge_boundaries(model, theta)
    except HDModelError as exc:
        raise Lanelet2ExportError(f"theta: {exc}") from exc
    out = Lanelet2Export(path, ll0, epsg, warnings=warnings)
    skipped = sorted(set(model.edges) - set(bounds))
    if skipped:
        out.warnings.append(f"SD edges {skipped}: no extent between their ports (the ports pass each other); "
                            "no lanes written for them")
    plan, out.joints_merged = _plan(model, bounds)

    projector = UtmProjector(Origin(*ll0))
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp.osm")
    rebuilt: set[int] = set()
    try:
        while True:
            lmap, starts, ids = _materialize(lanelet2, plan)
            errors = lanelet2.io.writeRobust(str(tmp), lmap, projector)
            if errors:
                raise Lanelet2ExportError(f"{path}: lanelet2 reported {len(errors)} error(s) writing the map: "
                                          f"{_errors(errors)}")
            loaded, errors = lanelet2.io.loadRobust(str(tmp), projector)
            if errors:
                raise Lanelet2ExportError(f"{path}: lanelet2 reported {len(errors)} error(s) reading the map back: "
                                          f"{_errors(errors)}")
            flipped = {ll.id for ll in loaded.laneletLayer
                       if (ll.leftBound[0].id, ll.rightBound[0].id) != starts[ll.id]}
            todo = [i for i, lid in enumerate(ids) if lid in flipped and _next_shape(plan, i)]
            if not todo:
                break
            rebuilt.update(todo)
        publish(tmp, path)   # fsync + rename: a reader never sees half a map
    finally:
        if tmp.exists():
            tmp.unlink()

    by_key = {lane.key: lid for lane, lid in zip(plan.lanes, ids)}
    for lane, lid in zip(plan.lanes, ids):
        if lane.key[0] == "lane":
            out.lanes[lane.key[1:]] = lid
        else:
            cid = (by_key[lane.key[1]], by_key[lane.key[2]])
            out.connectors[cid] = lid
            out.connector_node[lid] = lane.key[3]
    out.rebuilt = sorted(ids[i] for i in rebuilt)
    out.reoriented = sorted(flipped)
    if out.rebuilt:
        out.warnings.append(f"{len(out.rebuilt)} lanelet(s) with folded bounds rebuilt with simpler bounds "
                            f"(lanelet2 re-orients folded ones on load): {out.rebuilt[:10]}")
    if out.reoriented:
        out.warnings.append(f"{len(out.reoriented)} lanelet(s) still re-oriented by lanelet2 on load (their bounds "
                            f"cross; routing through them is lost): {out.reoriented[:10]}")
    return out
