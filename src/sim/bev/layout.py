"""What the BEV world takes from an HD map: road surface, paint, curbs and drivable lanes (thesis 4.3.1, 4.4.1).

``MapLayout`` is the HD map reduced to the geometry the scene renders: road and intersection
polygons (asphalt), painted lines with a dashed flag, road borders (curbs) and the lane centrelines
the vehicle drives, plus a coarse road mask / distance field used to place obstacles.

The HD map type carries no paint pattern, so a line is painted dashed where the lanes on both its
sides drive the same way (a lane change is allowed there) and solid otherwise (ours).
``assume_markings``: CommonRoad files converted from OSM carry no line markings, so every boundary
between two lanes is 'virtual'; for a map without a single painted line the world assumes the
usual paint between neighbouring lanes outside intersections (ours). The returned map is used for
the labels too, so paint and labels agree.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np
from scipy.spatial import cKDTree

from src.maps.hd_map import LANE_LINE, VIRTUAL, HDMap
from src.maps.sd_map import resample_polyline


@dataclass(frozen=True)
class PaintedLine:
    points: np.ndarray      # (N, 2) world
    dashed: bool


@dataclass
class MapLayout:
    road_polygons: list[np.ndarray]
    intersection_polygons: list[np.ndarray]
    lines: list[PaintedLine]
    borders: list[np.ndarray]
    lo: np.ndarray                 # map bounds (lanes) without margin
    hi: np.ndarray
    coarse_cell_m: float
    coarse_origin: np.ndarray      # world xy of coarse cell (0, 0) corner
    coarse_road: np.ndarray        # (H, W) bool road or intersection
    coarse_dist: np.ndarray        # (H, W) float32 distance to the road surface, m (0 on road)
    centre_pts: np.ndarray         # (K, 2) lane centreline points, 0.5 m apart
    centre_dir: np.ndarray         # (K, 2) unit tangents there
    centre_tree: cKDTree

    def coarse_index(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        ij = np.floor((np.asarray(xy) - self.coarse_origin) / self.coarse_cell_m).astype(int)
        h, w = self.coarse_road.shape
        ok = (ij[:, 0] >= 0) & (ij[:, 0] < w) & (ij[:, 1] >= 0) & (ij[:, 1] < h)
        return np.clip(ij[:, 1], 0, h - 1), np.clip(ij[:, 0], 0, w - 1), ok

    def road_distance(self, xy: np.ndarray) -> np.ndarray:
        """Distance (m) from points to the road surface; far outside the raster counts as far."""
        r, c, ok = self.coarse_index(np.atleast_2d(xy))
        return np.where(ok, self.coarse_dist[r, c], 1e3)


def assume_markings(hd: HDMap) -> HDMap:
    """``hd`` unchanged if it has any lane line; else neighbour boundaries outside intersections painted."""
    if any(k == LANE_LINE for ln in hd.lanes.values() for k in (ln.left_kind, ln.right_kind)):
        return hd
    lanes = {}
    for k, ln in hd.lanes.items():
        change = {}
        for side in ("left", "right"):
            other = getattr(ln, f"{side}_neighbour")
            if (getattr(ln, f"{side}_kind") == VIRTUAL and other is not None and not ln.in_intersection
                    and not hd.lanes[other].in_intersection):
                change[f"{side}_kind"] = LANE_LINE
        lanes[k] = replace(ln, **change) if change else ln
    return HDMap(lanes, dict(hd.segments), dict(hd.sections), dict(hd.roads), dict(hd.intersections), hd.epsg,
                 hd.origin.copy(), hd.source, hd.name)


def _dashed(lane, side: str, lanes: dict) -> bool:
    other = getattr(lane, f"{side}_neighbour")
    return other is not None and other in lanes and not getattr(lane, f"{side}_neighbour_opposite")


def painted_lines(hd: HDMap) -> list[PaintedLine]:
    """Lane-line boundaries of the map, each once, with the dashed guess described above."""
    seen, out = set(), []
    for lane in hd.lanes.values():
        if lane.in_intersection:       # as the labels (hd_raster): no lines painted across junctions
            continue
        for side in ("left", "right"):
            if getattr(lane, f"{side}_kind") != LANE_LINE:
                continue
            p = np.asarray(getattr(lane, side), float)
            a, b = tuple(np.round(p[0], 2)), tuple(np.round(p[-1], 2))
            key = (min(a, b), max(a, b))
            if key in seen:
                continue
            seen.add(key)
            out.append(PaintedLine(p, _dashed(lane, side, hd.lanes)))
    return out


def fill_polygons(mask: np.ndarray, polygons: list[np.ndarray], origin: np.ndarray, cell_m: float,
                  value: int = 1) -> np.ndarray:
    """Rasterise world polygons into ``mask`` (rows = y, cols = x) with quarter-cell precision.

    One fillPoly call per polygon: given several, cv2 fills by parity, so overlaps become holes."""
    shift = 2
    for p in polygons:
        if len(p) < 3:
            continue
        ring = np.round((np.asarray(p) - origin) / cell_m * (1 << shift) - 0.5 * (1 << shift)).astype(np.int32)
        cv2.fillPoly(mask, [ring], int(value), lineType=cv2.LINE_8, shift=shift)
    return mask


def distance_to(mask: np.ndarray) -> np.ndarray:
    """Euclidean distance (cells, float32) from every cell to the nearest True cell of ``mask``."""
    if not mask.any():
        return np.full(mask.shape, np.float32(1e6))
    return cv2.distanceTransform((~mask).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)


def build_layout(hd: HDMap, coarse_cell_m: float = 0.5, margin_m: float = 60.0) -> MapLayout:
    lo, hi = hd.bounds()
    origin = lo - margin_m
    w, h = (np.ceil((hi - lo + 2 * margin_m) / coarse_cell_m).astype(int) + 1)
    road = np.zeros((h, w), np.uint8)
    junctions = hd.intersection_polygons() + [ln.polygon() for ln in hd.lanes.values() if ln.in_intersection]
    fill_polygons(road, hd.road_polygons() + junctions, origin, coarse_cell_m)
    dist = distance_to(road > 0) * coarse_cell_m
    pts, dirs = [], []
    for lane in hd.lanes.values():
        c = resample_polyline(lane.centerline(), 0.5)
        if len(c) < 2:
            continue
        d = np.gradient(c, axis=0)
        d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9)
        pts.append(c)
        dirs.append(d)
    centre_pts, centre_dir = np.concatenate(pts), np.concatenate(dirs)
    return MapLayout(hd.road_polygons(), junctions, painted_lines(hd), hd.road_borders(), lo, hi,
                     coarse_cell_m, origin, road.astype(bool), dist, centre_pts, centre_dir, cKDTree(centre_pts))
