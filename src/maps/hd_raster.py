"""BEV label rasters from an HD map: background / road / intersection / lane line (thesis 4.3.2, 4.4.3).

The BEV segmenter's four classes (thesis 4.3.2) and the road IoU of the evaluation (4.4.3) are
drawn from the HD map here, with one grid convention for everyone:

- the grid is centred on the vehicle at ``center_xy`` (map frame) with heading ``yaw``;
- image up = vehicle x (forward), image left = vehicle y (left) (REP-103 seen from above):
  row 0 is the farthest forward, column 0 the farthest left;
- cell (r, c) has its centre at vehicle-frame
  x = (H/2 - r - 0.5) * res,  y = (W/2 - c - 0.5) * res;
  ``grid_coordinates`` gives the map-frame xy of every cell centre.

A cell takes the class of the geometry covering its centre: an exact scanline fill at the cell
centres (``fill_polygons``, numpy). cv2.fillPoly was not used: it rounds both span ends to the
nearest pixel, which grows every polygon by half a cell on each side (a 0.3 m line at 0.1 m cells
would come out 4 cells wide). Drawing order, later wins: road (lane polygons outside
intersections) -> intersection (intersection polygons and their lanes) -> lane lines (painted
lines between lanes outside intersections, as strips ``lane_line_width_m`` wide).
"""

from __future__ import annotations

import numpy as np

from src.maps.hd_map import HDMap

BACKGROUND, ROAD, INTERSECTION, LANE_LINE = 0, 1, 2, 3
CLASS_NAMES = ("background", "road", "intersection", "lane_line")
LANE_LINE_WIDTH_M = 0.3   # ours: about 2 painted-line widths (0.12-0.25 m in Germany), visible at 0.1-0.2 m cells


def _rotation(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s], [s, c]])


def grid_coordinates(center_xy, yaw: float, shape: tuple[int, int], resolution: float) -> np.ndarray:
    """(H, W, 2) map-frame xy of every cell centre of the BEV grid (convention in the module doc)."""
    h, w = shape
    x = (h / 2 - np.arange(h) - 0.5) * resolution          # per row
    y = (w / 2 - np.arange(w) - 0.5) * resolution          # per column
    vx, vy = np.meshgrid(x, y, indexing="ij")
    v = np.stack([vx, vy], axis=-1)
    return v @ _rotation(yaw).T + np.asarray(center_xy, float)


def world_to_pixel(pts: np.ndarray, center_xy, yaw: float, shape: tuple[int, int], resolution: float) -> np.ndarray:
    """(N, 2) map-frame points -> (N, 2) continuous (column, row) pixel coordinates, centres at integers."""
    h, w = shape
    v = (np.asarray(pts, float) - np.asarray(center_xy, float)) @ _rotation(yaw)
    return np.stack([w / 2 - 0.5 - v[:, 1] / resolution, h / 2 - 0.5 - v[:, 0] / resolution], axis=1)


def fill_polygons(shape: tuple[int, int], polys: list[np.ndarray]) -> np.ndarray:
    """(H, W) bool: cells whose centre lies inside any polygon (even-odd rule per polygon).

    Polygons are (N, 2) continuous (column, row) pixel coordinates with cell centres at integers.
    A centre on an edge belongs to the cell on its right / below (half-open spans), so polygons
    that tile the plane cover each cell once.
    """
    h, w = shape
    mask = np.zeros(h * (w + 1), np.int32)
    polys = [np.asarray(p, float) for p in polys if len(p) >= 3]
    if not polys:
        return np.zeros((h, w), bool)
    p0 = np.concatenate(polys)
    p1 = np.concatenate([np.roll(p, -1, axis=0) for p in polys])
    pid = np.concatenate([np.full(len(p), i) for i, p in enumerate(polys)])
    x0, y0, x1, y1 = p0[:, 0], p0[:, 1], p1[:, 0], p1[:, 1]
    r0 = np.maximum(np.ceil(np.minimum(y0, y1)), 0)            # rows whose centre is in [ylo, yhi)
    r1 = np.minimum(np.ceil(np.maximum(y0, y1)) - 1, h - 1)
    n = np.where(y0 != y1, r1 - r0 + 1, 0).clip(0).astype(np.int64)
    if n.sum() == 0:
        return np.zeros((h, w), bool)
    e = np.repeat(np.arange(len(n)), n)
    start = np.repeat(np.cumsum(n) - n, n)
    rows = r0[e] + (np.arange(len(e)) - start)
    xs = x0[e] + (rows - y0[e]) / (y1[e] - y0[e]) * (x1[e] - x0[e])
    order = np.lexsort((xs, rows, pid[e]))
    xs, rows = xs[order], rows[order].astype(np.int64)
    a = np.clip(np.ceil(xs[0::2]), 0, w).astype(np.int64)      # fill columns [a, b)
    b = np.clip(np.ceil(xs[1::2]), 0, w).astype(np.int64)
    r = rows[0::2]
    size = h * (w + 1)
    mask += np.bincount(r * (w + 1) + a, minlength=size).astype(np.int32)
    mask -= np.bincount(r * (w + 1) + b, minlength=size).astype(np.int32)
    return np.cumsum(mask.reshape(h, w + 1), axis=1)[:, :w] > 0


def _strip_polygons(line: np.ndarray, width: float) -> list[np.ndarray]:
    """Quads around each segment of ``line`` plus octagons at its vertices (a buffered polyline)."""
    out, r = [], width / 2
    d = np.diff(line, axis=0)
    n = np.linalg.norm(d, axis=1)
    ok = n > 1e-9
    for p0, p1, dd, nn in zip(line[:-1][ok], line[1:][ok], d[ok], n[ok]):
        off = np.array([-dd[1], dd[0]]) / nn * r
        out.append(np.array([p0 + off, p1 + off, p1 - off, p0 - off]))
    ang = np.linspace(0, 2 * np.pi, 9)[:-1] + np.pi / 8
    ring = np.stack([np.cos(ang), np.sin(ang)], axis=1) * r / np.cos(np.pi / 8)
    for p in line[1:-1]:
        out.append(p + ring)
    return out


class LabelRasterizer:
    """Caches an HD map's label geometry so that many BEV crops can be drawn quickly."""

    def __init__(self, hd: HDMap, lane_line_width_m: float = LANE_LINE_WIDTH_M):
        if lane_line_width_m <= 0:
            raise ValueError(f"lane_line_width_m: {lane_line_width_m}; expected a positive width in metres")
        self.road = hd.road_polygons()
        self.intersection = hd.intersection_polygons() + [ln.polygon() for ln in hd.lanes.values()
                                                          if ln.in_intersection]
        self.lines = [q for line in hd.lane_lines() for q in _strip_polygons(line, lane_line_width_m)]
        self._boxes = {k: self._bbox(getattr(self, k)) for k in ("road", "intersection", "lines")}

    @staticmethod
    def _bbox(polys: list[np.ndarray]) -> np.ndarray:
        if not polys:
            return np.zeros((0, 4))
        return np.array([[p[:, 0].min(), p[:, 1].min(), p[:, 0].max(), p[:, 1].max()] for p in polys])

    def _fill(self, img, key: str, value: int, center_xy, yaw, shape, resolution) -> None:
        polys, box = getattr(self, key), self._boxes[key]
        if not polys:
            return
        reach = 0.5 * np.hypot(*shape) * resolution + resolution
        cx, cy = center_xy
        near = ((box[:, 0] <= cx + reach) & (box[:, 2] >= cx - reach)
                & (box[:, 1] <= cy + reach) & (box[:, 3] >= cy - reach))
        pix = [world_to_pixel(polys[i], center_xy, yaw, shape, resolution) for i in np.flatnonzero(near)]
        if pix:
            img[fill_polygons(shape, pix)] = value

    def labels(self, center_xy, yaw: float, shape: tuple[int, int], resolution_m: float) -> np.ndarray:
        h, w = (int(s) for s in shape)
        if h <= 0 or w <= 0 or resolution_m <= 0:
            raise ValueError(f"shape {shape} / resolution_m {resolution_m}: "
                             "expected positive (H, W) and metres per cell")
        img = np.zeros((h, w), np.uint8)
        center_xy = np.asarray(center_xy, float)
        for key, value in (("road", ROAD), ("intersection", INTERSECTION), ("lines", LANE_LINE)):
            self._fill(img, key, value, center_xy, float(yaw), (h, w), float(resolution_m))
        return img


def rasterize_labels(hd: HDMap, center_xy, yaw: float, shape: tuple[int, int] = (256, 256), resolution_m: float = 0.2,
                     lane_line_width_m: float = LANE_LINE_WIDTH_M) -> np.ndarray:
    """(H, W) uint8 classes 0 background, 1 road, 2 intersection, 3 lane line around the vehicle."""
    return LabelRasterizer(hd, lane_line_width_m).labels(center_xy, yaw, shape, resolution_m)


def rasterize_road_mask(hd: HDMap, center_xy, yaw: float, shape: tuple[int, int] = (256, 256),
                        resolution_m: float = 0.2) -> np.ndarray:
    """(H, W) bool: drivable surface (road, intersection or lane line) — the road class of the IoU."""
    return rasterize_labels(hd, center_xy, yaw, shape, resolution_m) != BACKGROUND
