"""Distance transform of an SD map's centrelines on a 0.5 m grid (thesis 3.3.3, "Implementation").

f_D(z, x, M), the distance from a lidar point to the nearest map edge, costs O(|E|) per point; the
thesis precomputes it once per map on cells of r_c = 0.5 m so that every evaluation is a lookup.
Edges are rasterised by dense sampling (step r_c / 2), then scipy's exact Euclidean distance
transform gives the distance from every cell centre to the nearest centreline cell.
Lookups outside the grid return ``outside`` (a large distance: "far from any road").
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import distance_transform_edt

from src.maps.sd_map import SDMap, resample_polyline


class RoadDistanceMap:
    def __init__(self, sd_map: SDMap, cell: float = 0.5, margin: float = 60.0, max_distance: float = 50.0):
        if cell <= 0:
            raise ValueError(f"cell: {cell}, expected a positive cell size in metres (thesis r_c = 0.5)")
        lo, hi = sd_map.bounds(margin)
        self.cell = float(cell)
        self.origin = lo
        self.shape = tuple(int(np.ceil((hi[k] - lo[k]) / cell)) + 1 for k in (1, 0))   # (rows=y, cols=x)
        occupied = np.zeros(self.shape, dtype=bool)
        for e in sd_map.edges:
            p = resample_polyline(e.polyline, cell / 2)
            ij = self._cells(p)
            occupied[ij[:, 1], ij[:, 0]] = True
        self.distance = (distance_transform_edt(~occupied) * cell).astype(np.float32)
        np.minimum(self.distance, max_distance, out=self.distance)
        self.outside = float(max_distance)
        # border cells read as "far": lookups clip to the grid instead of masking (faster)
        self.distance[[0, -1], :] = self.outside
        self.distance[:, [0, -1]] = self.outside
        self._flat = self.distance.ravel()
        self._inv = 1.0 / self.cell

    def _cells(self, pts: np.ndarray) -> np.ndarray:
        ij = np.floor((pts - self.origin) / self.cell).astype(np.int64)
        return np.clip(ij, 0, np.array(self.shape[::-1]) - 1)

    def lookup_xy(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Like ``lookup`` for separate coordinate arrays (no stacking in the hot loop)."""
        cols = np.clip((x - self.origin[0]) * self._inv, 0, self.shape[1] - 1).astype(np.intp)
        rows = np.clip((y - self.origin[1]) * self._inv, 0, self.shape[0] - 1).astype(np.intp)
        rows *= self.shape[1]
        rows += cols
        return self._flat[rows]

    def lookup(self, pts: np.ndarray) -> np.ndarray:
        """Distance (m) from points (..., 2) in the map frame to the nearest centreline (nearest cell)."""
        pts = np.asarray(pts, dtype=float)
        cols = np.clip((pts[..., 0] - self.origin[0]) * self._inv, 0, self.shape[1] - 1).astype(np.intp)
        rows = np.clip((pts[..., 1] - self.origin[1]) * self._inv, 0, self.shape[0] - 1).astype(np.intp)
        return self._flat[rows * self.shape[1] + cols]
