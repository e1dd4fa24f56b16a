"""Best HD map model parameters for a ground-truth HD map and its SD map (thesis 4.3.3, "HD Map
Initialization": "calculate the parameter values that would generate an HD map that best matches
the ground truth").

Correspondences (ours):
- SD edge -> GT road: the road id ``derive_sd_map`` stores in ``osm_way_id`` when every edge's id
  names a road of the GT map; otherwise the road whose centreline is nearest on average to the
  edge's points (1 m samples);
- SD intersection node -> GT intersection (lane-ful or lane-less junction): one-to-one assignment
  (Hungarian) on node-to-polygon-centroid distance, pairs farther than ``MATCH_M`` dropped.

Knots (rb, lb, line): the knot's normal line (``REACH_M`` each side) is intersected with the left
and right boundaries of every non-intersection lane of the edge's road; each lane crossed on both
sides gives an interval of t (offset along the normal). The union of the intervals (gaps below
``GAP_M`` closed) that contains t = 0, or lies nearest to it, is the road there: its ends are
rb / lb; the lane ends strictly inside it (merged within ``LINE_MERGE_M``) are the lane lines, used
only when there are exactly L of them. A knot whose line misses the road is not measured.
Ports: the GT road end at the matched intersection is the line through the outermost boundary end
points of the road's end section; its crossing with the SD polyline is the port centre (theta_d),
its direction against the outward normal theta_a, its end points theta_r / theta_l. So rendering
the fit reproduces the GT port corners exactly; the intersection polygon joins them with straight
lines (the thesis's model limitation, 4.4.3).

Port refinement (``ports="region"``, ours; what ``train.py model=maplite_prior`` uses): the model
joins the port corners by straight chords, so the GT road ends (above) are not the ports whose
rendering best matches a junction with flared kerbs (a port far out makes a chord that cuts
across the kerb corners). Per intersection, each port's distance is then chosen from a 1 m grid
(``PORT_GRID_M`` up to ``PORT_MAX_M``, at most ``PORT_MAX_FRAC`` of the edge), with its line
perpendicular and its ends on the fitted road boundaries there, or kept at the GT road end,
whichever gives the highest road-region IoU in a window around the node (``PORT_WINDOW_M`` beyond
the farthest GT port, raster ``PORT_RES_M``); coordinate ascent over the node's ports,
``PORT_SWEEPS`` sweeps. Default ``ports="geometric"`` keeps the GT road ends (known-answer tests).

Intersection corners (ours, beyond the thesis, whose model joins ports by straight lines, 4.4.3):
``fit_corner_round`` picks the one model constant ``corner_round`` (src.runtime.maplite2.hdmap.render:
0 = chords, 1 = circular arcs tangent to both road boundaries) from ``CORNER_GRID`` that gives the
highest mean road-region IoU over the given fits (the prior uses its training maps' fits).
Per corner (``fit_hd_map(corners=True)``, ours, beyond the thesis; the model's per-corner mode,
src.runtime.maplite2.hdmap.model): after the ports, each corner's k is chosen from ``CORNER_FIT_GRID``
(0 .. CORNER_K_MAX) by the road-region IoU against the GT in a window around that corner (the
bounding box of its two port ends and its control point V, ``CORNER_FIT_MARGIN_M`` wider, raster
``CORNER_FIT_RES_M``), the node's other corners at their current values (``CORNER_FIT_SWEEPS``
coordinate-ascent sweeps from ``CORNER_FIT_INIT``). A corner is measured when its IoU over the
grid varies by more than ``CORNER_FIT_MIN_RANGE`` (a corner drawn as a chord whatever its k, e.g.
the straight side of a T-junction, is not); ties go to the smaller k; an unmeasured corner gets
the median of the map's measured ones. ``fit_corners`` takes any GT region (a callable), so a
known-answer test can give it a rendered map with known corners.

Unmeasured parameters get values interpolated along the edge from measured knots (else a
nominal ``NOMINAL_LANE_WIDTH_M`` layout) so that the fitted map renders everywhere; ``measured``
says which values the prior may learn from. Fit quality: road-region IoU of the rendered fit
against the GT label raster (src.maps.hd_raster, road + intersection + lane line cells).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment

from src.maps.hd_map import HDMap
from src.maps.hd_raster import (
    BACKGROUND,
    LabelRasterizer,
    fill_polygons,
    world_to_pixel,
)
from src.maps.sd_map import SDMap, resample_polyline
from src.runtime.maplite2.hdmap.model import CORNER_K_MAX, KNOT_DIST_M, HDMapModel
from src.runtime.maplite2.hdmap.render import (
    RenderedMap,
    corner_control,
    corner_geometry,
    intersection_ring,
    render,
)

REACH_M = 20.0              # ours: half length of a knot's normal line (> 8 m SD error + half a wide road)
GAP_M = 0.5                 # ours: lanes closer than this belong to one road surface
LINE_MERGE_M = 0.2          # ours: lane boundary hits this close are one lane line
MATCH_M = 30.0              # ours: SD node to GT intersection centroid, farther = unmatched
NOMINAL_LANE_WIDTH_M = 3.5  # ours: fill value where an edge has no measured knot
IOU_RESOLUTION_M = 0.5      # ours: raster cell of the fit IoU
PORT_GRID_M = 1.0           # ours: step of the candidate port distances (ports="region")
PORT_MIN_M = 1.0            # ours: nearest candidate port to the node
PORT_MAX_M = 30.0           # ours: farthest candidate port
PORT_MAX_FRAC = 0.45        # ours: candidate port at most this fraction of the edge from the node
PORT_WINDOW_M = 15.0        # ours: IoU window half size = farthest GT port + this
PORT_RES_M = 0.5            # ours: raster cell of the port refinement IoU
PORT_SWEEPS = 2             # ours: coordinate-ascent sweeps over a node's ports
PORT_FITS = ("geometric", "region")
CORNER_GRID = (0.0, 0.125, 0.25, 0.375, 0.5, 0.625, 0.75, 1.0, 1.25, 1.5)   # ours: candidate corner shapes
CORNER_FIT_GRID = tuple(np.round(np.arange(0.0, CORNER_K_MAX + 1e-9, 0.125), 3))   # ours: per-corner candidates
CORNER_FIT_MARGIN_M = 1.0   # ours: the per-corner window beyond the corner's triangle
CORNER_FIT_RES_M = 0.2      # ours: raster cell of the per-corner fit
CORNER_FIT_SWEEPS = 2       # ours: coordinate-ascent sweeps over a node's corners
CORNER_FIT_INIT = 0.25      # ours: start value of every corner (the global fit's k)
CORNER_FIT_MIN_RANGE = 0.002   # ours: IoU range over the grid below this = the corner is not measured


@dataclass
class FitResult:
    model: HDMapModel            # mean = the fitted parameters
    measured: np.ndarray         # (P,) bool: value taken from the GT (else filled)
    iou: float                   # road-region IoU of the rendered fit against the GT raster
    name: str = ""
    stats: dict = field(default_factory=dict)

    @property
    def theta(self) -> np.ndarray:
        return self.model.mean


# ---- geometry helpers ------------------------------------------------------------------------
def _line_hits(origin: np.ndarray, direction: np.ndarray, reach: float, poly: np.ndarray) -> np.ndarray:
    """t values where origin + t * direction (|t| <= reach) crosses polyline ``poly``."""
    a, b = poly[:-1], poly[1:]
    d = b - a
    w = a - origin
    den = direction[0] * d[:, 1] - direction[1] * d[:, 0]
    ok = np.abs(den) > 1e-12
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (w[:, 0] * d[:, 1] - w[:, 1] * d[:, 0]) / den
        u = (w[:, 0] * direction[1] - w[:, 1] * direction[0]) / den
    keep = ok & (u >= -1e-9) & (u <= 1 + 1e-9) & (np.abs(t) <= reach)   # ends inclusive despite rounding
    return t[keep]


def _cross_polyline(frame, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
    """Arc lengths where the SD polyline of ``frame`` crosses the infinite line through p0, p1."""
    d = p1 - p0
    n = np.array([-d[1], d[0]]) / max(np.linalg.norm(d), 1e-12)
    side = (frame.p - p0) @ n
    out = []
    for i in range(len(side) - 1):
        if side[i] == 0:
            out.append(frame.cum[i])
        elif side[i] * side[i + 1] < 0:
            f = side[i] / (side[i] - side[i + 1])
            out.append(frame.cum[i] + f * (frame.cum[i + 1] - frame.cum[i]))
    if side[-1] == 0:
        out.append(frame.cum[-1])
    return np.array(out)


def _project(frame, q: np.ndarray) -> float:
    """Arc length of the point of the SD polyline nearest to q."""
    a, b = frame.p[:-1], frame.p[1:]
    d = b - a
    f = np.clip(np.einsum("ij,ij->i", q - a, d) / np.maximum(np.einsum("ij,ij->i", d, d), 1e-12), 0, 1)
    dist = np.linalg.norm(a + f[:, None] * d - q, axis=1)
    i = int(np.argmin(dist))
    return float(frame.cum[i] + f[i] * (frame.cum[i + 1] - frame.cum[i]))


# ---- correspondences -------------------------------------------------------------------------
def edge_roads(hd: HDMap, sd: SDMap) -> dict[int, int]:
    """SD edge id -> GT road id (see the module doc)."""
    if all(e.osm_way_id in hd.roads for e in sd.edges):
        return {e.id: e.osm_way_id for e in sd.edges}
    lines = {r: resample_polyline(hd.road_centerline(r), 1.0) for r in hd.roads}
    out = {}
    for e in sd.edges:
        q = resample_polyline(e.polyline, 1.0)
        best, best_d = -1, np.inf
        for r, c in lines.items():
            d = np.sqrt(((q[:, None, :] - c[None, :, :]) ** 2).sum(-1)).min(axis=1).mean()
            if d < best_d:
                best, best_d = r, d
        out[e.id] = best
    return out


def node_intersections(hd: HDMap, sd: SDMap, nodes: list[int]) -> dict[int, int]:
    """SD intersection node -> GT intersection id (one-to-one, nearest centroids)."""
    xs = sorted(hd.intersections)
    if not nodes or not xs:
        return {}
    c = np.array([hd.intersections[x].centroid for x in xs])
    p = np.array([sd.nodes[n].xy for n in nodes])
    cost = np.linalg.norm(p[:, None, :] - c[None, :, :], axis=2)
    rows, cols = linear_sum_assignment(cost)
    return {nodes[i]: xs[j] for i, j in zip(rows, cols) if cost[i, j] <= MATCH_M}


def _road_end_points(hd: HDMap, road_id: int, at_start: bool) -> np.ndarray:
    """Boundary end points of the lanes of the road's first (or last) section at that road end."""
    road = hd.roads[road_id]
    cl = hd.road_centerline(road_id)
    ref = cl[0] if at_start else cl[-1]
    sid = road.section_ids[0] if at_start else road.section_ids[-1]
    pts = []
    for g in hd.sections[sid].segment_ids:
        for k in hd.segments[g].lane_ids:
            ln = hd.lanes[k]
            first = np.linalg.norm(0.5 * (ln.left[0] + ln.right[0]) - ref)
            last = np.linalg.norm(0.5 * (ln.left[-1] + ln.right[-1]) - ref)
            pts += [ln.left[0], ln.right[0]] if first <= last else [ln.left[-1], ln.right[-1]]
    return np.array(pts)


# ---- the fit ---------------------------------------------------------------------------------
def _fit_knots(model: HDMapModel, hd: HDMap, roads: dict[int, int], theta, measured) -> None:
    road_lanes: dict[int, list] = {}
    for ln in hd.lanes.values():
        if not ln.in_intersection and ln.road_id >= 0 and (ln.twin is None or ln.id > ln.twin):
            road_lanes.setdefault(ln.road_id, []).append(ln)
    for eid, ek in model.edges.items():
        lanes = road_lanes.get(roads.get(eid, -1), [])
        for k in range(len(ek.s)):
            o, n = ek.base[k], ek.normal[k]
            iv = []
            for ln in lanes:
                tl, tr = _line_hits(o, n, REACH_M, ln.left), _line_hits(o, n, REACH_M, ln.right)
                if len(tl) and len(tr):
                    a, b = tl[np.argmin(np.abs(tl))], tr[np.argmin(np.abs(tr))]
                    iv.append((min(a, b), max(a, b)))
            if not iv:
                continue
            iv.sort()
            comps = [[iv[0][0], iv[0][1], [iv[0][0], iv[0][1]]]]
            for a, b in iv[1:]:
                if a <= comps[-1][1] + GAP_M:
                    comps[-1][1] = max(comps[-1][1], b)
                    comps[-1][2] += [a, b]
                else:
                    comps.append([a, b, [a, b]])
            lo, hi, ends = min(comps, key=lambda c: 0.0 if c[0] <= 0 <= c[1] else min(abs(c[0]), abs(c[1])))
            theta[ek.rb[k]], theta[ek.lb[k]] = lo, hi
            measured[ek.rb[k]] = measured[ek.lb[k]] = True
            inner = np.sort([t for t in ends if lo + LINE_MERGE_M < t < hi - LINE_MERGE_M])
            lines = []
            for t in inner:
                if lines and t - lines[-1][-1] <= LINE_MERGE_M:
                    lines[-1].append(t)
                else:
                    lines.append([t])
            if ek.n_lines and len(lines) == ek.n_lines:
                theta[ek.lines[k]] = [np.mean(g) for g in lines]
                measured[ek.lines[k]] = True


def _fill_knots(model: HDMapModel, theta, measured) -> None:
    for ek in model.edges.values():
        right, left = ek.lanes_right, ek.lanes_left
        for arr, nominal in ((ek.rb, -right * NOMINAL_LANE_WIDTH_M), (ek.lb, left * NOMINAL_LANE_WIDTH_M)):
            m = measured[arr]
            theta[arr[~m]] = np.interp(ek.s[~m], ek.s[m], theta[arr[m]]) if m.any() else nominal
        for j in range(ek.n_lines):
            arr = ek.lines[:, j]
            m = measured[arr]
            if m.any():
                theta[arr[~m]] = np.interp(ek.s[~m], ek.s[m], theta[arr[m]])
            else:
                frac = (j + 1) / (ek.n_lines + 1)
                theta[arr] = theta[ek.rb] + frac * (theta[ek.lb] - theta[ek.rb])


def _fit_ports(model: HDMapModel, hd: HDMap, sd: SDMap, roads, xmatch, theta, measured) -> int:
    n_ok = 0
    for p in model.ports:
        fr = model.frames[p.edge]
        road = roads.get(p.edge, -1)
        ok = road in hd.roads and p.node in xmatch
        if ok:
            x = xmatch[p.node]
            ends = hd.roads[road].ends
            cl = hd.road_centerline(road)
            node_xy = sd.nodes[p.node].xy
            if ends[0] == x and ends[1] != x:
                at_start = True
            elif ends[1] == x and ends[0] != x:
                at_start = False
            else:   # both or neither end at x: the centreline end nearer the SD node
                at_start = np.linalg.norm(cl[0] - node_xy) <= np.linalg.norm(cl[-1] - node_xy)
            pts = _road_end_points(hd, road, at_start)
            ok = len(pts) >= 2
        if not ok:
            d = min(NOMINAL_LANE_WIDTH_M * p.cross_lanes / 2 + 2.0, 0.45 * fr.length)
            theta[list(p.params)] = [d, 0.0, p.lanes_right * NOMINAL_LANE_WIDTH_M, p.lanes_left * NOMINAL_LANE_WIDTH_M]
            continue
        # outward frame at the road end, to tell the right corner from the left one
        s_mid = _project(fr, pts.mean(axis=0))
        t_out = fr.tangent(s_mid) * (1.0 if p.end == 0 else -1.0)
        n_left = np.array([-t_out[1], t_out[0]])
        proj = pts @ n_left
        c_r, c_l = pts[np.argmin(proj)], pts[np.argmax(proj)]
        cross = _cross_polyline(fr, c_r, c_l)
        s = float(cross[np.argmin(np.abs(cross - s_mid))]) if len(cross) else s_mid
        centre = fr.point(s)
        t_out = fr.tangent(s) * (1.0 if p.end == 0 else -1.0)
        n_left = np.array([-t_out[1], t_out[0]])
        direction = (c_l - c_r) / max(np.linalg.norm(c_l - c_r), 1e-9)
        a = np.arctan2(n_left[0] * direction[1] - n_left[1] * direction[0], n_left @ direction)
        d = s if p.end == 0 else fr.length - s
        theta[list(p.params)] = [d, a, (centre - c_r) @ direction, (c_l - centre) @ direction]
        measured[list(p.params)] = True
        n_ok += 1
    return n_ok


def _port_candidate(model: HDMapModel, theta: np.ndarray, p, d: float) -> list[float]:
    """(d, a, r, l) of a port line at distance ``d``: perpendicular, ends on the fitted road boundaries."""
    ek, fr = model.edges[p.edge], model.frames[p.edge]
    s = d if p.end == 0 else fr.length - d
    rb, lb = float(np.interp(s, ek.s, theta[ek.rb])), float(np.interp(s, ek.s, theta[ek.lb]))
    r, l = (-rb, lb) if p.end == 0 else (lb, -rb)
    return [d, 0.0, max(r, 0.0), max(l, 0.0)]


def _window_iou(model: HDMapModel, theta: np.ndarray, gt: np.ndarray, centre: np.ndarray, half: float) -> float:
    """Road-region IoU of the model at ``theta`` against ``gt``, the square window of half size
    ``half`` around ``centre`` (raster ``PORT_RES_M``, axis-aligned)."""
    lo, hi = centre - half - 1.0, centre + half + 1.0
    rings = [r for r in render(model, theta).road_region()
             if np.all(r.max(axis=0) >= lo) and np.all(r.min(axis=0) <= hi)]
    est = fill_polygons(gt.shape, [world_to_pixel(r, centre, 0.0, gt.shape, PORT_RES_M) for r in rings])
    union = np.count_nonzero(gt | est)
    return float(np.count_nonzero(gt & est) / union) if union else 1.0


def _refine_ports(model: HDMapModel, hd: HDMap, theta: np.ndarray, measured: np.ndarray) -> dict:
    """Port distances whose rendering best matches the GT around each intersection (module doc)."""
    labeller = LabelRasterizer(hd)
    gains = []
    for node, order in model.intersections.items():
        ports = [model.ports[i] for i in order if measured[model.ports[i].params[0]]]
        if not ports:
            continue
        centre = np.asarray(model.sd.nodes[node].xy, float)
        half = max(theta[p.params[0]] for p in ports) + PORT_WINDOW_M
        n = int(np.ceil(2 * half / PORT_RES_M))
        shape = (n, n)
        gt = labeller.labels(centre, 0.0, shape, PORT_RES_M) != BACKGROUND

        def iou(th, gt=gt, centre=centre, half=half) -> float:
            return _window_iou(model, th, gt, centre, half)

        best = start = iou(theta)
        for _ in range(PORT_SWEEPS):
            changed = False
            for p in ports:
                idx = list(p.params)
                keep = theta[idx].copy()
                d_max = min(PORT_MAX_M, PORT_MAX_FRAC * model.frames[p.edge].length)
                for d in np.arange(PORT_MIN_M, d_max + 1e-9, PORT_GRID_M):
                    theta[idx] = _port_candidate(model, theta, p, float(d))
                    v = iou(theta)
                    if v > best + 1e-9:
                        best, keep, changed = v, theta[idx].copy(), True
                theta[idx] = keep
            if not changed:
                break
        gains.append(best - start)
    return {"port_refine_nodes": len(gains), "port_refine_iou_gain_mean": float(np.mean(gains)) if gains else 0.0}


def gt_region_fn(hd: HDMap):
    """(centre, shape, resolution) -> bool GT drivable raster of ``hd`` (axis-aligned), for ``fit_corners``."""
    labeller = LabelRasterizer(hd)
    return lambda centre, shape, res: labeller.labels(centre, 0.0, shape, res) != BACKGROUND


def fit_corners(model: HDMapModel, theta: np.ndarray, measured: np.ndarray, region, grid=CORNER_FIT_GRID) -> dict:
    """Each corner's k (in ``theta``, per-corner mode) best matching the GT drivable region
    ``region(centre, shape, resolution)`` around it (module doc); marks the measured ones."""
    if not model.corner_params:
        raise ValueError("fit_corners: the model has no corner parameters; expected HDMapModel(corner_params=True)")
    grid = sorted({float(k) for k in grid})
    theta[[c.param for c in model.corners]] = CORNER_FIT_INIT
    windows = {}
    static = render(model, theta, corner_round=0.0)   # roads (k does not move them) and other nodes' rings
    for c in model.corners:
        ctl = corner_control(*corner_geometry(model, theta, c))
        if ctl is None:
            continue
        p0, _, p1, _ = corner_geometry(model, theta, c)
        pts = np.stack([p0, ctl[0], p1])
        lo, hi = pts.min(axis=0) - CORNER_FIT_MARGIN_M, pts.max(axis=0) + CORNER_FIT_MARGIN_M
        centre = 0.5 * (lo + hi)
        shape = (int(np.ceil((hi[0] - lo[0]) / CORNER_FIT_RES_M)), int(np.ceil((hi[1] - lo[1]) / CORNER_FIT_RES_M)))
        gt = region(centre, shape, CORNER_FIT_RES_M)
        rings = [r for r, n in zip(static.intersections, static.intersection_nodes) if n != c.node] + static.roads
        rings = [r for r in rings if np.all(r.max(axis=0) >= lo) and np.all(r.min(axis=0) <= hi)]
        base = fill_polygons(shape, [world_to_pixel(r, centre, 0.0, shape, CORNER_FIT_RES_M) for r in rings])
        windows[c.index] = (gt, base, centre, shape)
    by_node: dict[int, list] = {}
    for c in model.corners:
        if c.index in windows:
            by_node.setdefault(c.node, []).append(c)
    ranges = {}
    for node, corners in by_node.items():
        ks = {c.left_of: theta[c.param] for c in model.corners if c.node == node}
        for _ in range(CORNER_FIT_SWEEPS):
            changed = False
            for c in corners:
                gt, base, centre, shape = windows[c.index]
                ious = []
                for k in grid:
                    ks[c.left_of] = k
                    ring = intersection_ring(model, theta, node, ks)
                    est = base | fill_polygons(shape, [world_to_pixel(ring, centre, 0.0, shape, CORNER_FIT_RES_M)])
                    union = np.count_nonzero(gt | est)
                    ious.append(np.count_nonzero(gt & est) / union if union else 1.0)
                ious = np.array(ious)
                best = grid[int(np.flatnonzero(ious >= ious.max() - 1e-12)[0])]
                changed |= best != theta[c.param]
                theta[c.param] = ks[c.left_of] = best
                ranges[c.index] = float(np.ptp(ious))
            if not changed:
                break
    for c in model.corners:
        measured[c.param] = ranges.get(c.index, 0.0) > CORNER_FIT_MIN_RANGE
    idx = np.array([c.param for c in model.corners], dtype=int)
    if idx.size:
        m = measured[idx]
        theta[idx[~m]] = float(np.median(theta[idx[m]])) if m.any() else CORNER_FIT_INIT
    return {"corners": len(model.corners), "corners_measured": int(measured[idx].sum()) if idx.size else 0}


def fit_hd_map(hd: HDMap, sd: SDMap, knot_dist: float = KNOT_DIST_M, iou_resolution_m: float = IOU_RESOLUTION_M,
               name: str = "", ports: str = "geometric", corners: bool = False) -> FitResult:
    """The model of ``sd`` whose parameters best reproduce ``hd`` (module doc), with its road-region IoU.

    ``ports``: "geometric" (the GT road ends) or "region" (refined for the rendered region, module doc).
    ``corners``: the per-corner model (one fitted k per intersection corner, module doc)."""
    if ports not in PORT_FITS:
        raise ValueError(f"fit_hd_map: ports={ports!r}; expected one of {PORT_FITS}")
    model = HDMapModel(sd, knot_dist, corner_params=corners)
    theta = np.zeros(model.n_params)
    measured = np.zeros(model.n_params, bool)
    roads = edge_roads(hd, sd)
    xmatch = node_intersections(hd, sd, sorted(model.intersections))
    _fit_knots(model, hd, roads, theta, measured)
    _fill_knots(model, theta, measured)
    n_ports = _fit_ports(model, hd, sd, roads, xmatch, theta, measured)
    refine = _refine_ports(model, hd, theta, measured) if ports == "region" else {}
    if corners:
        refine.update(fit_corners(model, theta, measured, gt_region_fn(hd)))
    model = model.copy_values(theta, np.zeros(model.n_params))
    iou = road_region_iou(hd, render(model), iou_resolution_m) if iou_resolution_m else float("nan")
    knots = model.groups_union((0, 1))
    stats = {"params": model.n_params, "measured": int(measured.sum()),
             "knot_boundaries_measured": float(measured[knots].mean()) if knots.size else 0.0,
             "lane_lines_measured": float(measured[model.groups["line"]].mean()) if model.groups["line"].size else 0.0,
             "ports": len(model.ports), "ports_measured": n_ports, "intersections_matched": len(xmatch), "port_fit": ports, **refine}
    return FitResult(model, measured, iou, name or hd.name or hd.source, stats)


def _gt_region(hd: HDMap, resolution_m: float, bounds=None) -> tuple[np.ndarray, np.ndarray]:
    """GT drivable cells (road, intersection, lane line) of ``hd`` over its bounds (or ``bounds``,
    map frame) and the raster's centre."""
    lo, hi = hd.bounds(2.0) if bounds is None else (np.asarray(bounds[0], float), np.asarray(bounds[1], float))
    centre = 0.5 * (lo + hi)
    shape = (int(np.ceil((hi[0] - lo[0]) / resolution_m)), int(np.ceil((hi[1] - lo[1]) / resolution_m)))
    return LabelRasterizer(hd).labels(centre, 0.0, shape, resolution_m) != BACKGROUND, centre


def _region_iou(gt: np.ndarray, centre: np.ndarray, resolution_m: float, rendered: RenderedMap) -> float:
    est = fill_polygons(gt.shape, [world_to_pixel(p, centre, 0.0, gt.shape, resolution_m) for p in rendered.road_region()])
    union = np.count_nonzero(gt | est)
    return float(np.count_nonzero(gt & est) / union) if union else 1.0


def road_region_iou(hd: HDMap, rendered: RenderedMap, resolution_m: float = IOU_RESOLUTION_M,
                    bounds: tuple[np.ndarray, np.ndarray] | None = None) -> float:
    """IoU of the rendered road region (roads + intersections) against the GT drivable cells
    (road, intersection, lane line) of ``hd``, over the GT bounds (or ``bounds``, map frame)."""
    return _region_iou(*_gt_region(hd, resolution_m, bounds), resolution_m, rendered)


def fit_corner_round(fits, grid=CORNER_GRID, resolution_m: float = IOU_RESOLUTION_M) -> tuple[float, dict[str, float]]:
    """The corner shape k of ``grid`` with the highest mean road-region IoU over ``fits`` ((HDMap,
    FitResult) pairs, each rendered at its fitted theta with corners k), and the mean IoU per k.
    Ties go to the smaller k (0 = the thesis's chords)."""
    fits = list(fits)
    grid = sorted({float(k) for k in grid})
    if not fits or not grid or grid[0] < 0:
        raise ValueError(f"fit_corner_round: {len(fits)} fits, grid {grid}; expected fits and a grid of values >= 0")
    ious = np.zeros((len(fits), len(grid)))
    for i, (hd, f) in enumerate(fits):
        gt, centre = _gt_region(hd, resolution_m)   # once per map, not per candidate
        ious[i] = [_region_iou(gt, centre, resolution_m, render(f.model, corner_round=k)) for k in grid]
    table = {f"{k:g}": float(v) for k, v in zip(grid, ious.mean(axis=0))}
    best = max(grid, key=lambda k: (round(table[f"{k:g}"], 6), -k))
    return best, table
