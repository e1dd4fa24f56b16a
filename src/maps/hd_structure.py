"""Group an HD map's lanes into intersections, sections, segments and roads (thesis 4.3.1 layers).

Readers give lanes with routing successors/predecessors and lateral neighbours; this module adds
the upper layers of the HD map model.

Intersections. A lane is an intersection lane when
  (a) it has a *sibling* that is not its lateral neighbour: another successor of one of its
      predecessors (a branch) or another predecessor of one of its successors (a merge) whose
      area is not beside it but overlaps it (lane splits into side-by-side neighbours are
      lane-count transitions, not intersections); or
  (b) its centreline crosses the centreline of a lane that is neither a neighbour, a twin, a
      predecessor nor a successor.
Intersection lanes that are siblings, cross, follow one another or are neighbours form one
cluster. A cluster is an intersection when at least 3 arms meet there (arms = lateral groups of
the outside lanes entering or leaving it); smaller clusters stay road lanes. Its polygon is the
union of its lane polygons (rasterised at 0.2 m with cv2, closed by 1 m, outer contour).

Sections and segments. Outside intersections, lanes joined by lateral neighbour / twin relations
form one section (in Lanelet2 and CommonRoad neighbours share a whole boundary, so a section's
lanes have one longitudinal extent). Its lanes split by driving direction into 1 or 2 segments,
ordered right to left by their lateral offset. A section is therefore the longest stretch the
file does not subdivide; consecutive sections may have the same lane count (the SD derivation
merges those).

Roads. Sections chain into a road when one end of each links only to the other (no intersection
lane there). Each road's direction follows its one-way sections where it has any. Road ends that
link to intersection lanes end at that intersection. Ends that link directly to other roads' ends
meet at one node: the intersection one of them reaches, else a lane-less junction of their own
(e.g. a ramp splitting off a motorway lane edge, a roundabout exit; polygon = hull of the lane
ends, ``lane_ids = ()``), so the road graph keeps the file's topology.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import replace

import cv2
import numpy as np

from src.maps.components import UnionFind
from src.maps.hd_map import (
    HDIntersection,
    HDLane,
    HDMap,
    HDRoad,
    HDSection,
    HDSegment,
)

RASTER_RES_M = 0.2     # ours: intersection polygon union grid, finer than lane-line width
CLOSE_M = 1.0          # ours: closes slivers between adjacent lane polygons
MAX_UNION_CELLS = 25_000_000   # ours: 25 MB grid (a 1 km square at 0.2 m); wider clusters use coarser cells


def _lateral(lane: HDLane) -> list[int]:
    out = list(lane.neighbours())
    if lane.twin is not None:
        out.append(lane.twin)
    return out


def _lateral_groups(lanes: dict[int, HDLane], keys) -> dict[int, int]:
    """Lane id -> representative of its lateral group (neighbours and twins), within ``keys``."""
    keys = set(keys)
    uf = UnionFind(keys)
    for k in keys:
        for r in _lateral(lanes[k]):
            if r in keys:
                uf.union(k, r)
    return {k: uf.find(k) for k in keys}


def segments_cross(a: np.ndarray, b: np.ndarray, eps: float = 1e-6) -> bool:
    """Whether polylines a and b properly cross (touching at segment ends does not count)."""
    if (a[:, 0].max() < b[:, 0].min() or b[:, 0].max() < a[:, 0].min()
            or a[:, 1].max() < b[:, 1].min() or b[:, 1].max() < a[:, 1].min()):
        return False
    p, r = a[:-1, None, :], (a[1:] - a[:-1])[:, None, :]
    q, s = b[None, :-1, :], (b[1:] - b[:-1])[None, :, :]
    cross = lambda u, v: u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]
    den = cross(r, s)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = cross(q - p, s) / den
        u = cross(q - p, r) / den
    ok = (np.abs(den) > 1e-12) & (t > eps) & (t < 1 - eps) & (u > eps) & (u < 1 - eps)
    return bool(np.any(ok))


def _union_polygon(polys: list[np.ndarray]) -> np.ndarray:
    pts = np.concatenate(polys)
    lo = pts.min(axis=0) - 2 * CLOSE_M
    hi = pts.max(axis=0) + 2 * CLOSE_M
    # a cluster too wide for the 0.2 m grid (lanes km long) is rasterised coarser, never allocated
    res = max(RASTER_RES_M, float(np.sqrt(np.prod(hi - lo) / MAX_UNION_CELLS)))
    w, h = (np.ceil((hi - lo) / res).astype(int) + 1)
    img = np.zeros((h, w), np.uint8)
    shift = 4
    for p in polys:
        q = np.round((p - lo) / res * (1 << shift)).astype(np.int32)
        cv2.fillPoly(img, [q.reshape(-1, 1, 2)], 255, lineType=cv2.LINE_8, shift=shift)
    k = max(round(CLOSE_M / res), 1) | 1
    img = cv2.morphologyEx(img, cv2.MORPH_CLOSE, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k)))
    contours, _ = cv2.findContours(img, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    if not contours:
        hull = cv2.convexHull(pts.astype(np.float32)).reshape(-1, 2).astype(float)
        return np.concatenate([hull, hull[:1]])
    if len(contours) > 1:   # pieces that do not touch even after closing: take their joint hull
        c = cv2.convexHull(np.concatenate(contours))
    else:
        c = contours[0]
    c = cv2.approxPolyDP(c, 1.0, True).reshape(-1, 2).astype(float)   # 1 px tolerance (0.2 m on the default grid)
    ring = c * res + lo
    return np.concatenate([ring, ring[:1]])


def _hull_ring(pts: np.ndarray, pad: float = 0.5) -> np.ndarray:
    pts = np.asarray(pts, float)
    centre = pts.mean(axis=0)
    ang = np.linspace(0, 2 * np.pi, 9)[:-1]
    pts = np.concatenate([pts] + [centre + pad * np.stack([np.cos(ang), np.sin(ang)], 1)])
    hull = cv2.convexHull(pts.astype(np.float32)).reshape(-1, 2).astype(float)
    return np.concatenate([hull, hull[:1]])


# ---- intersections ---------------------------------------------------------------------------
def find_intersection_clusters(lanes: dict[int, HDLane]) -> list[list[int]]:
    group = _lateral_groups(lanes, lanes)
    siblings: dict[int, set[int]] = {k: set() for k in lanes}
    for ln in lanes.values():
        for p in ln.predecessors:
            siblings[ln.id] |= set(lanes[p].successors)
        for s in ln.successors:
            siblings[ln.id] |= set(lanes[s].predecessors)
        siblings[ln.id] = {x for x in siblings[ln.id] if x != ln.id and group[x] != group[ln.id]}
    cand = {k for k, v in siblings.items() if v}

    ids = sorted(lanes)
    centre = [lanes[k].centerline() for k in ids]
    box = np.array([[c[:, 0].min(), c[:, 1].min(), c[:, 0].max(), c[:, 1].max()] for c in centre])
    overlap = ((box[:, None, 0] <= box[None, :, 2]) & (box[None, :, 0] <= box[:, None, 2])
               & (box[:, None, 1] <= box[None, :, 3]) & (box[None, :, 1] <= box[:, None, 3]))
    crossings: set[tuple[int, int]] = set()
    for i, j in zip(*np.nonzero(np.triu(overlap, 1))):
        a, b = ids[i], ids[j]
        if group[a] == group[b] or b in lanes[a].successors or b in lanes[a].predecessors:
            continue
        if segments_cross(centre[i], centre[j]):
            crossings.add((a, b))
            cand |= {a, b}

    uf = UnionFind(cand)
    for a in cand:
        ln = lanes[a]
        for b in siblings[a] | set(ln.successors) | set(ln.predecessors) | set(_lateral(ln)):
            if b in cand:
                uf.union(a, b)
    for a, b in crossings:
        uf.union(a, b)

    clusters = []
    for members in uf.groups():
        inside = set(members)
        outside = {r for k in members for r in lanes[k].successors + lanes[k].predecessors} - inside
        arms = {group[r] for r in outside}
        if len(arms) >= 3:
            clusters.append(members)
    return clusters


# ---- sections and segments -------------------------------------------------------------------
def _order_right_to_left(lanes: dict[int, HDLane], ids: list[int], ref: HDLane, sign: int) -> tuple[int, ...]:
    c = ref.centerline(21)
    mid, tan = c[10], c[11] - c[9]
    tan = tan / (np.linalg.norm(tan) or 1.0)
    normal = np.array([-tan[1], tan[0]])          # left of the reference lane
    off = {k: float((lanes[k].centerline(21)[10] - mid) @ normal) for k in ids}
    return tuple(sorted(ids, key=lambda k: sign * off[k]))


def _sections(lanes: dict[int, HDLane], road_lane_ids) -> list[tuple[list[int], list[int]]]:
    """Each section as (lanes of direction +1, lanes of direction -1), each ordered right to left."""
    rep = _lateral_groups(lanes, road_lane_ids)
    groups: dict[int, list[int]] = {}
    for k, r in rep.items():
        groups.setdefault(r, []).append(k)
    out = []
    for members in sorted(groups.values(), key=min):
        members = set(members)
        ref = min(members)
        direction = {ref: 1}
        stack = [ref]
        while stack:
            k = stack.pop()
            ln = lanes[k]
            rel = [(ln.left_neighbour, -1 if ln.left_neighbour_opposite else 1),
                   (ln.right_neighbour, -1 if ln.right_neighbour_opposite else 1), (ln.twin, -1)]
            for r, flip in rel:
                if r is not None and r in members and r not in direction:
                    direction[r] = direction[k] * flip
                    stack.append(r)
        fwd = [k for k in members if direction.get(k, 1) == 1]
        back = [k for k in members if direction.get(k, 1) == -1]
        out.append((list(_order_right_to_left(lanes, fwd, lanes[ref], 1)),
                    list(_order_right_to_left(lanes, back, lanes[ref], -1)) if back else []))
    return out


def _end_links(lanes, fwd, back, end: str) -> set[int]:
    """Lanes beyond a section's end 'A' (start) or 'B' (end), relative to its +1 direction."""
    out = set()
    for k in fwd:
        out |= set(lanes[k].successors if end == "B" else lanes[k].predecessors)
    for k in back:
        out |= set(lanes[k].predecessors if end == "B" else lanes[k].successors)
    return out


# ---- assembly --------------------------------------------------------------------------------
def assemble_hd_map(lanes: dict[int, HDLane], epsg: int = 0, origin=None, source: str = "", name: str = "") -> HDMap:
    """Add intersections, sections, segments and roads to lanes that carry only their topology."""
    origin = np.zeros(2) if origin is None else np.asarray(origin, float)
    HDMap(lanes, epsg=epsg, origin=origin, source=source, name=name)   # reference checks first

    clusters = find_intersection_clusters(lanes)
    x_of = {k: i for i, members in enumerate(clusters) for k in members}
    road_ids = sorted(k for k in lanes if k not in x_of)
    secs = _sections(lanes, road_ids)
    sec_of = {}
    for i, (f, b) in enumerate(secs):
        for k in f + b:
            sec_of[k] = i

    # links of every section end: other sections and intersections reached
    links: dict[tuple[int, str], tuple[set[int], list[int]]] = {}
    for i, (f, b) in enumerate(secs):
        for end in "AB":
            beyond = _end_links(lanes, f, b, end)
            links[(i, end)] = ({sec_of[r] for r in beyond if r in sec_of},
                               [x_of[r] for r in beyond if r in x_of])

    def partner_end(i: int, end: str, j: int) -> str | None:
        for e in "AB":
            if i in links[(j, e)][0]:
                return e
        return None

    simple: dict[tuple[int, str], tuple[int, str]] = {}
    for (i, end), (secs_there, xs) in links.items():
        if len(secs_there) != 1 or xs:
            continue
        j = next(iter(secs_there))
        if j == i:
            continue
        e = partner_end(i, end, j)
        if e is None:
            continue
        back_secs, back_xs = links[(j, e)]
        if back_secs == {i} and not back_xs:
            simple[(i, end)] = (j, e)

    # chains: walk from sections whose ends are not both simple
    visited: set[int] = set()
    chains: list[list[tuple[int, bool]]] = []   # (section, reversed relative to chain)

    def walk(start: int, start_rev: bool) -> list[tuple[int, bool]]:
        chain = [(start, start_rev)]
        visited.add(start)
        cur, rev = start, start_rev
        while True:
            out_end = "A" if rev else "B"
            nxt = simple.get((cur, out_end))
            if nxt is None or nxt[0] in visited:
                return chain
            j, e = nxt
            rev = e == "B"
            chain.append((j, rev))
            visited.add(j)
            cur = j

    for i in range(len(secs)):
        if i in visited:
            continue
        if (i, "A") not in simple:
            chains.append(walk(i, False))
        elif (i, "B") not in simple:
            chains.append(walk(i, True))
    for i in range(len(secs)):   # rings of sections with no end
        if i not in visited:
            chains.append(walk(i, False))

    # road direction: along its one-way sections (majority)
    for c, chain in enumerate(chains):
        votes = sum((-1 if rev else 1) for i, rev in chain if not secs[i][1])
        if votes < 0:
            chains[c] = [(i, not rev) for i, rev in reversed(chain)]

    # road ends: intersections reached, or lane-less junctions for multi-way links
    def end_of(chain, first: bool) -> tuple[int, str]:
        i, rev = chain[0] if first else chain[-1]
        if first:
            return i, ("B" if rev else "A")
        return i, ("A" if rev else "B")

    # ends linked directly to other sections' ends (not simple continuations) meet at one node:
    # the intersection one of them reaches, else a lane-less junction of their own
    n_x = len(clusters)
    junction_uf = UnionFind([(i, e) for i in range(len(secs)) for e in "AB"])
    for (i, end), (secs_there, _) in links.items():
        if (i, end) in simple:
            continue
        for j in secs_there:
            e = partner_end(i, end, j)
            if e is not None and (j, e) not in simple:
                junction_uf.union((i, end), (j, e))
    target: dict[tuple[int, str], int] = {}
    junctions = []
    for g in junction_uf.groups():
        xs = [x for m in g for x in links[m][1]]
        if xs:
            t = Counter(xs).most_common(1)[0][0]
        elif len(g) >= 2:
            t = n_x + len(junctions)
            junctions.append(g)
        else:
            t = -1
        for m in g:
            target[m] = Counter(links[m][1]).most_common(1)[0][0] if links[m][1] else t

    def end_target(i: int, e: str) -> int:
        return target.get((i, e), -1)

    segments, sections, roads = {}, {}, {}
    lane_attr: dict[int, dict] = {}
    for r, chain in enumerate(chains):
        sec_ids = []
        for i, rev in chain:
            f, b = secs[i]
            parts = [f, b] if not rev else [b, f]
            seg_ids = []
            for lane_list in parts:
                if not lane_list:
                    continue
                g = len(segments)
                segments[g] = HDSegment(g, i, tuple(lane_list))
                seg_ids.append(g)
                for k in lane_list:
                    lane_attr[k] = {"road_id": r, "section_id": i, "segment_id": g}
            sections[i] = HDSection(i, r, tuple(seg_ids), forward=bool(parts[0]))
            sec_ids.append(i)
        a, b = end_of(chain, True), end_of(chain, False)
        roads[r] = HDRoad(r, tuple(sec_ids), (end_target(*a), end_target(*b)))

    intersections = {}
    for x, members in enumerate(clusters):
        poly = _union_polygon([lanes[k].polygon() for k in members])
        rids = sorted({r.id for r in roads.values() if x in r.ends})
        intersections[x] = HDIntersection(x, poly, tuple(members), tuple(rids))
        for k in members:
            lane_attr[k] = {"in_intersection": True, "intersection_id": x}
    for k, g in enumerate(junctions):
        x = n_x + k
        pts = []
        for i, e in g:
            f, b = secs[i]
            for lk in f:
                ln = lanes[lk]
                pts += [ln.left[-1], ln.right[-1]] if e == "B" else [ln.left[0], ln.right[0]]
            for lk in b:
                ln = lanes[lk]
                pts += [ln.left[0], ln.right[0]] if e == "B" else [ln.left[-1], ln.right[-1]]
        rids = sorted({r.id for r in roads.values() if x in r.ends})
        intersections[x] = HDIntersection(x, _hull_ring(np.array(pts)), (), tuple(rids))

    new_lanes = {k: replace(ln, **lane_attr.get(k, {})) for k, ln in lanes.items()}
    return HDMap(new_lanes, segments, sections, roads, intersections, epsg, origin, source, name)
