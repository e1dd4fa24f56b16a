"""Read an OpenStreetMap extract (XML .osm, .osm.bz2/.gz, or PBF) into an SDMap (thesis 3.3.1).

Drivable ``highway=*`` ways are split at every node shared with another drivable way (an
intersection) and at their ends; chains through degree-2 nodes stay one edge unless the way's
attributes change there (a 'joint' node). Longitude/latitude go to UTM with src.geometry.utm,
then to a local frame whose origin is the south-west corner of the roads' bounding box.

Parsing uses pyosmium; tags are interpreted here:
- ``oneway`` yes/true/1 (forward), -1/reverse (the way is reversed), roundabouts are one-way;
- ``lanes``, ``lanes:forward``, ``lanes:backward`` (defaults: 1 per direction, all forward if one-way);
- ``maxspeed`` "50", "30 mph", "50 km/h", "10 knots" -> m/s, anything else -> None.

Bad values (ARCHITECTURE.md "Errors and safety"; the limits are ``src.maps.sd_map``'s):
- a lane tag that is a number must give ``lanes`` 1..MAX_LANES (OSM counts the lanes for motor
  traffic, so a drivable way has at least one) and ``lanes:forward`` / ``lanes:backward``
  0..MAX_LANES ('1.5', a wide lane, counts whole lanes: 1); a way left with no lane in either
  direction (0/0), or a one-way way whose only direction has 0, is refused. One direction of 0
  on a two-way way is kept as tagged. Lane values that are not numbers ("2;3" uses its first
  entry, "two", "") fall back to the defaults: such tags are common in OSM and say nothing
  impossible;
- a ``maxspeed`` number must be in (0, MAX_SPEED_KMH] km/h;
- a node the file holds with a location out of range (lat beyond +-90, lon beyond +-180) is
  refused; a node the file does not hold (clipped at the extract's border) cuts the way there.
Every refusal is a MapFormatError naming the file, the way or node and the tag.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from src.maps.errors import MapFormatError, check_map_file
from src.maps.sd_map import MAX_LANES, MAX_SPEED_KMH, SDEdge, SDMap, SDNode
from src.geometry.utm import check_in_zone, lonlat_to_utm

DRIVABLE = frozenset({
    "motorway", "trunk", "primary", "secondary", "tertiary", "unclassified", "residential",
    "service", "living_street", "road",
    "motorway_link", "trunk_link", "primary_link", "secondary_link", "tertiary_link",
})
_UNDEFINED_COORD = 2**31 - 1   # osmium's fixed-point coordinate of a node the file does not hold
_SPEED_UNITS = {"": 1 / 3.6, "km/h": 1 / 3.6, "kmh": 1 / 3.6, "kph": 1 / 3.6, "mph": 0.44704, "knots": 0.514444}


def parse_maxspeed(value: str | None, where: str = "maxspeed") -> float | None:
    """'50' / '50 km/h' / '30 mph' / '10 knots' -> m/s; None, 'none', 'signals', 'DE:urban' -> None.
    A number outside (0, MAX_SPEED_KMH] km/h raises MapFormatError naming ``where``."""
    if not value:
        return None
    m = re.fullmatch(r"\s*([0-9]+(?:\.[0-9]+)?)\s*(km/h|kmh|kph|mph|knots)?\s*", value)
    if not m:
        return None
    mps = float(m.group(1)) * _SPEED_UNITS[m.group(2) or ""]
    if not (np.isfinite(mps) and 0.0 < mps <= MAX_SPEED_KMH / 3.6):
        raise MapFormatError(f"{where}: maxspeed={value!r} is {mps * 3.6:.4g} km/h; expected a speed limit in "
                             f"(0, {MAX_SPEED_KMH:g}] km/h (or a non-numeric value such as 'none')")
    return mps


def _int_tag(tags: dict, key: str, where: str, low: int) -> int | None:
    """The lane count of tag ``key``: None when absent or not a number (OSM noise: the defaults
    apply); MapFormatError for a number that cannot be a lane count (not finite, outside low..MAX_LANES)."""
    raw = tags.get(key)
    if raw is None:
        return None
    text = str(raw).split(";")[0].strip()
    try:
        value = float(text)
    except ValueError:
        return None   # malformed lane counts are common in OSM; fall back to the defaults
    if not (np.isfinite(value) and low <= int(value) <= MAX_LANES):
        raise MapFormatError(f"{where}: {key}={raw!r}; expected a number of lanes {low}..{MAX_LANES}")
    return int(value)   # '1.5' (a wide lane, used in OSM) counts as 1


def way_attributes(tags: dict, where: str = "way") -> dict:
    """The SDEdge attributes a way's tags give, in the way's own node order (plus 'reverse');
    MapFormatError naming ``where`` and the tag for impossible lane counts or speeds (module doc)."""
    oneway_tag = str(tags.get("oneway", "")).lower()
    reverse = oneway_tag in ("-1", "reverse")
    oneway = reverse or oneway_tag in ("yes", "true", "1") or tags.get("junction") in ("roundabout", "circular") \
        or tags.get("highway") == "motorway"
    lanes = _int_tag(tags, "lanes", where, low=1)
    fwd = _int_tag(tags, "lanes:forward", where, low=0)
    bwd = _int_tag(tags, "lanes:backward", where, low=0)
    if oneway:
        if fwd == 0:
            raise MapFormatError(f"{where}: lanes:forward=0 on a one-way way; expected >= 1 lane in its direction")
        fwd, bwd = fwd or lanes or 1, 0
    else:
        if fwd is None and bwd is None:
            fwd = bwd = max((lanes or 2) // 2, 1)
        elif fwd is None:
            fwd = max((lanes or bwd + 1) - bwd, 1)
        elif bwd is None:
            bwd = max((lanes or fwd + 1) - fwd, 1)
        if fwd + bwd == 0:
            raise MapFormatError(f"{where}: lanes:forward=0 and lanes:backward=0; expected >= 1 lane in at least "
                                 "one direction")
        if fwd + bwd > MAX_LANES:
            raise MapFormatError(f"{where}: lanes:forward + lanes:backward = {fwd + bwd}; expected at most "
                                 f"{MAX_LANES} lanes")
    return {"name": tags.get("name", ""), "highway": tags.get("highway", ""), "lanes_forward": int(fwd),
            "lanes_backward": int(bwd), "speed_limit_mps": parse_maxspeed(tags.get("maxspeed"), where),
            "oneway": bool(oneway), "reverse": reverse}


def _collect(path: Path, highways: frozenset) -> tuple[list, dict]:
    try:
        import osmium
    except ImportError as exc:  # pragma: no cover - dependency missing
        raise MapFormatError(f"{path}: reading OSM needs the 'osmium' package (pip install osmium)") from exc

    ways: list[tuple[int, list[int], dict]] = []
    locs: dict[int, tuple[float, float]] = {}
    bad: list[tuple[int, int, float, float]] = []   # (way, node, lon, lat) held by the file but out of range

    class Handler(osmium.SimpleHandler):
        def way(self, w):
            hw = w.tags.get("highway")
            if hw not in highways or w.tags.get("area") == "yes":
                return
            ids = []
            for n in w.nodes:
                loc = n.location
                if loc.valid():
                    locs[n.ref] = (loc.lon, loc.lat)
                elif loc.x != _UNDEFINED_COORD and not bad:
                    # the file has the node, but its location is out of range: not a clipped node
                    bad.append((w.id, n.ref, loc.x / 1e7, loc.y / 1e7))
                ids.append(n.ref)
            ways.append((w.id, ids, {t.k: t.v for t in w.tags}))

    try:
        Handler().apply_file(str(path), locations=True)
    except Exception as exc:  # osmium raises RuntimeError subclasses with terse messages
        raise MapFormatError(f"{path}: not a readable OSM XML/PBF file ({exc})") from exc
    if bad:
        way_id, node_id, lon, lat = bad[0]
        raise MapFormatError(f"{path}: node {node_id} of way {way_id} at lat {lat:.7g}, lon {lon:.7g}; expected "
                             "lat in [-90, 90] and lon in [-180, 180]")
    return ways, locs


def read_osm(path, highways=DRIVABLE, largest_component: bool = False) -> SDMap:
    """Read the drivable road network of an OSM file into an SDMap in a local UTM frame.

    Nodes referenced by a way but missing from the extract (clipped at its border) cut the way
    there: each run of consecutive located nodes becomes its own piece.
    """
    path = Path(path)
    check_map_file(path, "an OSM .osm, .osm.bz2 or .osm.pbf extract")
    ways, locs = _collect(path, frozenset(highways))
    if not ways:
        raise MapFormatError(f"{path}: no ways tagged highway in {sorted(highways)} (expected a road network)")

    pieces = []   # (way_id, node ids, attrs)
    for way_id, ids, tags in ways:
        attrs = way_attributes(tags, f"{path}: way {way_id}")
        if attrs.pop("reverse"):
            ids = ids[::-1]
        run: list[int] = []
        for nid in ids + [None]:
            if nid is not None and nid in locs:
                run.append(nid)
                continue
            if len(run) >= 2:
                pieces.append((way_id, run, attrs))
            run = []
    if not pieces:
        raise MapFormatError(f"{path}: drivable ways have fewer than 2 located nodes each")

    # A node is a graph node if it ends a piece or is used by more than one piece position.
    use = {}
    for _, run, _ in pieces:
        for nid in run:
            use[nid] = use.get(nid, 0) + 1
        use[run[0]] += 1
        use[run[-1]] += 1
    node_ids = sorted(n for n, c in use.items() if c >= 2)
    lon = np.array([locs[n][0] for n in node_ids] + [locs[n][0] for n in locs])
    lat = np.array([locs[n][1] for n in node_ids] + [locs[n][1] for n in locs])
    e_all, n_all, epsg = lonlat_to_utm(lon, lat)
    try:
        check_in_zone(lon, lat, epsg, where=f"{path}: node locations")
    except ValueError as exc:
        raise MapFormatError(str(exc)) from None
    xy_of = {n: (e, nn) for n, e, nn in zip(list(node_ids) + list(locs), e_all, n_all)}
    graph_set = set(node_ids)

    edges_raw = []   # (u_osm, v_osm, polyline, attrs, way_id)
    for way_id, run, attrs in pieces:
        start = 0
        for i in range(1, len(run)):
            if run[i] in graph_set or i == len(run) - 1:
                seg = run[start:i + 1]
                poly = np.array([xy_of[n] for n in seg], dtype=float)
                keep = np.concatenate([[True], np.linalg.norm(np.diff(poly, axis=0), axis=1) > 1e-3])
                poly = poly[keep]
                if len(poly) >= 2:
                    edges_raw.append((seg[0], seg[-1], poly, attrs, way_id))
                start = i
    if not edges_raw:
        raise MapFormatError(f"{path}: every drivable way has all its nodes at one location (within 1 mm); "
                             "expected roads of positive length")
    origin = np.min(np.concatenate([e[2] for e in edges_raw]), axis=0)
    origin = np.floor(origin)

    deg: dict[int, int] = {}
    for u, v, *_ in edges_raw:
        deg[u] = deg.get(u, 0) + 1
        deg[v] = deg.get(v, 0) + 1
    index = {osm: i for i, osm in enumerate(sorted(deg))}
    nodes = {}
    for osm, i in index.items():
        kind = "intersection" if deg[osm] >= 3 else ("terminal" if deg[osm] == 1 else "joint")
        nodes[i] = SDNode(id=i, xy=np.asarray(xy_of[osm]) - origin, kind=kind, osm_id=osm)
    edges = [SDEdge(id=k, u=index[u], v=index[v], polyline=poly - origin, osm_way_id=way_id, **attrs)
             for k, (u, v, poly, attrs, way_id) in enumerate(edges_raw)]
    sd = SDMap(nodes, edges, epsg=epsg, origin=origin, source=str(path))
    sd = merge_joints(sd)
    return sd.largest_component() if largest_component else sd


def merge_joints(sd: SDMap) -> SDMap:
    """Join the two edges at every degree-2 node whose attributes (and direction) agree."""
    attrs = lambda e: (e.name, e.highway, e.lanes_forward, e.lanes_backward, e.speed_limit_mps, e.oneway)
    edges = {e.id: e for e in sd.edges}
    at: dict[int, set[int]] = {n: set() for n in sd.nodes}
    for e in edges.values():
        at[e.u].add(e.id)
        at[e.v].add(e.id)
    from dataclasses import replace
    for n in list(sd.nodes):
        ids = at[n]
        if len(ids) != 2:
            continue
        a_id, b_id = sorted(ids)
        a, b = edges[a_id], edges[b_id]
        if a_id == b_id or attrs(a) != attrs(b) or {a.u, a.v} == {b.u, b.v}:
            continue
        # orient a to end at n and b to start at n
        if a.v != n:
            if a.oneway:
                a, b = b, a
                if a.v != n:
                    continue
            else:
                a = replace(a, u=a.v, v=a.u, polyline=a.polyline[::-1], lanes_forward=a.lanes_backward,
                            lanes_backward=a.lanes_forward)
        if b.u != n:
            if b.oneway:
                continue
            b = replace(b, u=b.v, v=b.u, polyline=b.polyline[::-1], lanes_forward=b.lanes_backward,
                        lanes_backward=b.lanes_forward)
        if a.v != n or b.u != n:
            continue
        merged = replace(a, v=b.v, polyline=np.concatenate([a.polyline, b.polyline[1:]]))
        del edges[a_id], edges[b_id]
        edges[merged.id] = merged
        at[n] = set()
        for end in (a.u, b.v):
            at[end].discard(a_id)
            at[end].discard(b_id)
            at[end].add(merged.id)
    kept = list(edges.values())
    used = {x for e in kept for x in (e.u, e.v)}
    deg = {}
    for e in kept:
        deg[e.u] = deg.get(e.u, 0) + 1
        deg[e.v] = deg.get(e.v, 0) + 1
    nodes = {k: replace(v, kind="intersection" if deg[k] >= 3 else ("terminal" if deg[k] == 1 else "joint"))
             for k, v in sd.nodes.items() if k in used}
    out = SDMap(nodes, kept, sd.epsg, sd.origin, sd.source)
    return out.subset(sorted(kept, key=lambda e: e.id))
