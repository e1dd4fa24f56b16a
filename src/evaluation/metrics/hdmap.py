"""The two HD map metrics of thesis 4.4.3 / Table 4.2, from road-region polygons.

- Vehicle trace accuracy: the fraction of the driven path that lies inside the estimated road
  region (roads and intersections); "the vehicle always drove on the road".
- Road-region IoU: the estimated road region against the ground-truth HD map's drivable cells
  (road, intersection, lane line: src.maps.hd_raster, as the fit IoU of
  src.runtime.maplite2.hdmap.fit), counted only inside the swath around the driven path, "to include
  only the portion of the map likely to have passed within range of the onboard sensors".

Everything is rasterised on one map-frame grid (``EvalGrid``) with the project's one polygon
rasteriser (``hd_raster.fill_polygons``: a cell belongs to a region when its centre is inside), so
the estimate and the ground truth are drawn identically. The path is resampled every
``PATH_STEP_M`` and each sample takes its cell's value; the swath holds the cells whose centre lies
within ``half_width`` of the path (nearest distance to the densely resampled polyline).

``moved_ground_truth`` draws the ground truth moved by the SD map's error field: a prior placed on
the SD map with every parameter right (ours, for reading the prior row of Table 4.2).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from src.maps.hd_map import HDMap
from src.maps.hd_raster import BACKGROUND, LabelRasterizer, fill_polygons, grid_coordinates, world_to_pixel
from src.maps.sd_map import resample_polyline

FIXED_POINT_ITERATIONS = 8  # ours: q = p - d(q) contracts by |grad d| (~ SD error / 50 m) per step
PATH_STEP_M = 0.1          # ours: path samples for the trace and the swath (well below a 0.2 m cell)


@dataclass(frozen=True)
class EvalGrid:
    """An axis-aligned map-frame grid (hd_raster convention with yaw = 0: row 0 at the largest x)."""

    centre: np.ndarray        # (2,) map-frame centre
    shape: tuple[int, int]
    resolution: float

    @classmethod
    def around(cls, points: np.ndarray, margin_m: float, resolution: float) -> EvalGrid:
        """The grid covering ``points`` grown by ``margin_m`` on every side."""
        pts = np.asarray(points, float).reshape(-1, 2)
        if not len(pts) or not np.all(np.isfinite(pts)):
            raise ValueError(f"EvalGrid.around: points {pts.shape}; expected finite (N >= 1, 2) map-frame points")
        if resolution <= 0 or margin_m < 0:
            raise ValueError(f"EvalGrid.around: resolution {resolution}, margin {margin_m}; expected > 0 and >= 0")
        lo, hi = pts.min(0) - margin_m, pts.max(0) + margin_m
        shape = (int(np.ceil((hi[0] - lo[0]) / resolution)) + 1, int(np.ceil((hi[1] - lo[1]) / resolution)) + 1)
        return cls(0.5 * (lo + hi), shape, float(resolution))

    def pixels(self, pts: np.ndarray) -> np.ndarray:
        """(N, 2) map-frame points -> continuous (column, row), cell centres at integers."""
        return world_to_pixel(np.asarray(pts, float), self.centre, 0.0, self.shape, self.resolution)

    def fill(self, rings) -> np.ndarray:
        """(H, W) bool: cells whose centre is inside any of the map-frame polygons ``rings``."""
        return fill_polygons(self.shape, [self.pixels(r) for r in rings if len(r) >= 3])

    def cells(self) -> np.ndarray:
        """(H, W, 2) map-frame centre of every cell."""
        return grid_coordinates(self.centre, 0.0, self.shape, self.resolution)

    def lookup(self, mask: np.ndarray, pts: np.ndarray) -> np.ndarray:
        """(N,) value of ``mask`` at the cell holding each point (False outside the grid)."""
        cr = np.rint(self.pixels(pts)).astype(int)
        h, w = self.shape
        inside = (cr[:, 0] >= 0) & (cr[:, 0] < w) & (cr[:, 1] >= 0) & (cr[:, 1] < h)
        out = np.zeros(len(cr), bool)
        out[inside] = mask[cr[inside, 1], cr[inside, 0]]
        return out


def _path(path: np.ndarray) -> np.ndarray:
    p = np.asarray(path, float)
    if p.ndim != 2 or p.shape[1] != 2 or len(p) < 2 or not np.all(np.isfinite(p)):
        raise ValueError(f"path: shape {p.shape}; expected a finite (N >= 2, 2) map-frame polyline")
    return resample_polyline(p, PATH_STEP_M)


def swath_mask(grid: EvalGrid, path: np.ndarray, half_width: float) -> np.ndarray:
    """(H, W) bool: cells whose centre is within ``half_width`` metres of the driven path."""
    if not half_width > 0:
        raise ValueError(f"half_width: {half_width}; expected a positive distance in metres")
    d, _ = cKDTree(_path(path)).query(grid.cells().reshape(-1, 2), distance_upper_bound=half_width)
    return (d <= half_width).reshape(grid.shape)


def ground_truth_mask(hd: HDMap | LabelRasterizer, grid: EvalGrid) -> np.ndarray:
    """(H, W) bool: drivable cells (road, intersection, lane line) of the ground-truth HD map."""
    labeller = hd if isinstance(hd, LabelRasterizer) else LabelRasterizer(hd)
    return labeller.labels(grid.centre, 0.0, grid.shape, grid.resolution) != BACKGROUND


def trace_accuracy(estimate: np.ndarray, grid: EvalGrid, path: np.ndarray) -> float:
    """Fraction of the driven path (samples every PATH_STEP_M) inside the estimated road region."""
    return float(grid.lookup(estimate, _path(path)).mean())


def road_iou(estimate: np.ndarray, truth: np.ndarray, swath: np.ndarray) -> float:
    """IoU of two road masks counted inside ``swath`` (1.0 when both are empty there)."""
    if not (estimate.shape == truth.shape == swath.shape):
        raise ValueError(f"road_iou: masks {estimate.shape}, {truth.shape}, swath {swath.shape}; expected one shape")
    e, t = estimate & swath, truth & swath
    union = np.count_nonzero(e | t)
    return float(np.count_nonzero(e & t) / union) if union else 1.0


@dataclass
class SequenceScorer:
    """The grid, ground truth and swath of one sequence, computed once; ``score`` per estimated map."""

    grid: EvalGrid
    truth: np.ndarray
    swath: np.ndarray
    path: np.ndarray

    @classmethod
    def build(cls, hd: HDMap | LabelRasterizer, path: np.ndarray, half_width: float = 15.0,
              resolution: float = 0.2) -> SequenceScorer:
        grid = EvalGrid.around(path, half_width + 2 * resolution, resolution)
        return cls(grid, ground_truth_mask(hd, grid), swath_mask(grid, path, half_width), np.asarray(path, float))

    def mask(self, rings) -> np.ndarray:
        return self.grid.fill(rings)

    def score(self, rings) -> dict[str, float]:
        """{"trace_accuracy", "iou"} of the road region given as map-frame polygons."""
        return self.score_mask(self.mask(rings))

    def score_mask(self, est: np.ndarray) -> dict[str, float]:
        """{"trace_accuracy", "iou"} of a road mask on this scorer's grid."""
        return {"trace_accuracy": trace_accuracy(est, self.grid, self.path), "iou": road_iou(est, self.truth, self.swath)}


def moved_ground_truth(hd: HDMap | LabelRasterizer, grid: EvalGrid, field) -> np.ndarray:
    """(H, W) bool on ``grid``: the ground truth's drivable cells moved by the displacement ``field``
    ((N, 2) -> (N, 2) metres, smooth, |grad| < 1): cell p is road when the truth is road at q with
    q + d(q) = p. With the SD map's own error field this is the true HD map expressed exactly
    relative to the SD map: what an SD-relative prior with every parameter right draws
    (experiments/hdmap_prior_bound.py)."""
    p = grid.cells().reshape(-1, 2)
    q = p.copy()
    for _ in range(FIXED_POINT_ITERATIONS):
        q = p - field(q)
    reach = float(np.max(np.abs(p - q))) if len(p) else 0.0
    pad = int(np.ceil(reach / grid.resolution)) + 2          # the truth is drawn wherever some q falls
    wide = EvalGrid(grid.centre, (grid.shape[0] + 2 * pad, grid.shape[1] + 2 * pad), grid.resolution)
    return wide.lookup(ground_truth_mask(hd, wide), q).reshape(grid.shape)
