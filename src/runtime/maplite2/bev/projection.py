"""BEV projection on the car: accumulate painted lidar scans and grid them around the vehicle (thesis 4.3.2).

"We first accumulate a set of N consecutive pointclouds P_{t-N} .. P_t in the vehicle frame ...
Each point is then painted with RGB values by projecting the point into the image frame. Next,
each of the colored pointclouds ... are projected into the current vehicle frame. Although each
frame requires N - 1 transformations, each pointcloud need only be painted once." Then the
accumulated cloud is gridded with mean intensity, minimum height and median colour, at several
resolutions, each cell taking the finest resolution that has data.

* ``BevAccumulator`` is that loop: ``add`` paints a scan once on arrival and stores it in the
  world (odometry) frame relative to its first pose (float32 keeps 0.1 mm at 1 km), keeping the
  last ``n_scans``; ``project`` maps every stored scan into the current vehicle frame and grids it.
  Each stored scan is sorted into tiles of its own heading frame (strips across the heading,
  lateral tiles one coarsest cell wide within a strip): ``project`` reads only the tiles that can
  reach the grid (far-behind or far-aside points of old scans are skipped without being touched),
  and consecutive points fall into the same few cells, which keeps the scatter passes in cache.
  The points no camera saw are stored after the seen ones (each part in tile order) and go to the
  grid as pieces without colour, so they skip the colour histograms. (A cell's float64 intensity
  sum is then taken in another order, seen points first; that can change only its last bit, and the
  benchmark frames are bit-identical to those of the single order.)
  The reachable tile ranges of all scans are found in one batch of small array operations, passed
  on as views (no copies), in region order (see ``aggregate``). Goal (ours): 40 scans in
  <= 100 ms on one core; ``experiments/bench_bev_projection.py`` measures it.
* ``project_bev`` is the functional form: clouds each with their transform to the current frame.
* ``BevFrame`` holds channels (5, H, W) {intensity mean, height min, R, G, B median} with NaN where
  no data, the resolution used per cell and ``valid_fraction``.

The grid, camera and aggregation parts live in ``grid``, ``camera`` and ``aggregate``
(which says why it is hand-written and how it reaches the rate). numpy + OpenCV only.
Bad input: empty or all-NaN clouds give an all-NaN frame with ``valid_fraction == 0``; NaN points
are dropped; wrong shapes raise ValueError naming the argument.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from src.runtime.maplite2.bev.aggregate import COLOUR_BINS, Piece, accumulate, colour_to_bins, combine_levels
from src.runtime.maplite2.bev.camera import CameraModel, PaintedCloud, paint_points
from src.runtime.maplite2.bev.grid import BevGridSpec, cell_centers, grid_affine, invert_pose, pose_matrix

__all__ = ["BevAccumulator", "BevFrame", "BevGridSpec", "CameraModel", "CHANNELS", "PaintedCloud",
           "cell_centers", "paint_points", "pose_matrix", "project_bev"]

CHANNELS = ("intensity", "height", "red", "green", "blue")
N_SCANS = 40   # thesis 4.4.1: "an accumulated lidar pointcloud ... over a four second interval", 10 Hz frames


@dataclass
class BevFrame:
    channels: np.ndarray            # (5, H, W) float32: intensity mean, height min, R, G, B median (0..255); NaN none
    resolution: np.ndarray          # (H, W) float32 metres of the level intensity/height came from; NaN none
    colour_resolution: np.ndarray   # (H, W) float32 metres of the level R, G, B came from; NaN none
    spec: BevGridSpec
    count: np.ndarray               # (H, W) int32 lidar points per finest cell
    n_points: int                   # points that fell inside the grid
    n_read: int = 0                 # points binned (inside the grid or on its border) after slice culling

    @property
    def valid(self) -> np.ndarray:
        """(H, W) cells with lidar data at some resolution."""
        return np.isfinite(self.resolution)

    @property
    def valid_fraction(self) -> float:
        return float(self.valid.mean())


def _frame(pieces: list[Piece], spec: BevGridSpec, bins: int) -> BevFrame:
    stats = accumulate(pieces, spec, bins)
    channels, res, cres = combine_levels(stats, spec, bins)
    return BevFrame(channels, res, cres, spec, stats.count.astype(np.int32), stats.n_points,
                    sum(len(p.points) for p in pieces))


def _points(points, name: str) -> np.ndarray:
    p = np.asarray(points, dtype=np.float32)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"{name}: points have shape {p.shape}, expected (N, 3) x, y, z in metres")
    return p


def _intensity(intensity, n: int, name: str) -> np.ndarray:
    i = np.asarray(intensity, dtype=np.float64).reshape(-1) if np.ndim(intensity) else None
    if i is None or i.shape != (n,):
        raise ValueError(f"{name}: intensity has shape {np.shape(intensity)}, expected ({n},) for {n} points")
    return i


def _rgb(rgb, n: int, name: str) -> np.ndarray:
    c = np.asarray(rgb, dtype=np.float32)
    if c.shape != (n, 3):
        raise ValueError(f"{name}: rgb has shape {c.shape}, expected ({n}, 3) colour in 0..255 (NaN = unseen)")
    return c


def project_bev(clouds, rgb=None, spec: BevGridSpec | None = None, colour_bins: int = COLOUR_BINS) -> BevFrame:
    """Grid clouds [(points (N, 3), intensity (N,), T_current_scan (4, 4) or SE(2))] into the current
    vehicle frame; ``rgb`` optional list of (N, 3) colours (0..255, NaN unseen), one per cloud."""
    spec = spec or BevGridSpec()
    if not 1 <= int(colour_bins) <= 255:
        raise ValueError(f"project_bev: colour_bins={colour_bins!r}, expected 1..255")
    if rgb is not None and len(rgb) != len(clouds):
        raise ValueError(f"project_bev: rgb has {len(rgb)} entries for {len(clouds)} clouds; expected one per cloud")
    pieces = []
    for k, cloud in enumerate(clouds):
        if not isinstance(cloud, (tuple, list)) or len(cloud) != 3:
            raise ValueError(f"clouds[{k}]: expected (points (N, 3), intensity (N,), T_current_scan (4, 4))")
        pts = _points(cloud[0], f"clouds[{k}]")
        inten = _intensity(cloud[1], len(pts), f"clouds[{k}]")
        t = pose_matrix(cloud[2], f"clouds[{k}] T_current_scan")
        colour = None if rgb is None or rgb[k] is None else _rgb(rgb[k], len(pts), f"rgb[{k}]")
        keep = np.isfinite(pts).all(axis=1) & np.isfinite(inten)
        if not keep.all():
            pts, inten = pts[keep], inten[keep]
            colour = None if colour is None else colour[keep]
        cb = None if colour is None else colour_to_bins(colour, colour_bins)
        pieces.append(Piece(np.ascontiguousarray(pts), grid_affine(spec, t), inten, cb))
    return _frame(pieces, spec, colour_bins)


@dataclass
class _Stored:
    points: np.ndarray        # (n, 3) float32 world frame minus the accumulator origin: the n_seen points a
                              # camera saw, sorted by `tile`, then the unseen ones, sorted by `tile`
    intensity: np.ndarray     # (n,) float64
    colour_bins: np.ndarray | None   # (3, n_seen) uint8 of the seen points (all >= 1); None without colour
    axis: np.ndarray          # (2,) unit heading of the scan in the world frame
    tile: np.ndarray          # (n,) int64, sorted within each part: strip * 2**32 + lateral tile + 2**31
    z_range: tuple            # (min, max) world z of the points
    n_seen: int = 0           # points [0, n_seen) carry colour; [n_seen, n) are counted for lidar only


_LATERAL_OFFSET = 2 ** 31
_UNSEEN_OFFSET = 2 ** 62     # added to the sort key of unseen points, so they follow the seen ones


def _lateral_extent(along: np.ndarray, lat: np.ndarray, lo: np.ndarray, hi: np.ndarray):
    """Per scan k, lateral min / max of the convex hull of its points (along[k], lat[k]) (S, P) inside
    each of its strips lo[k, j] <= along < hi[k, j] (S, J); NaN where the hull misses the strip. Uses
    every segment between two points, which contains the hull's edges, and the points themselves.
    All scans at once: a frame's 40 scans in one set of small array operations."""
    i, j = np.triu_indices(along.shape[1], 1)
    pa, pl, qa, ql = along[:, i], lat[:, i], along[:, j], lat[:, j]          # (S, segments)
    da, dl = (qa - pa)[:, None, :], (ql - pl)[:, None, :]
    out_lo = np.full(lo.shape, np.inf)
    out_hi = np.full(lo.shape, -np.inf)
    for bound in (lo, hi):
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (bound[:, :, None] - pa[:, None, :]) / da
            ok = (t >= 0) & (t <= 1) & np.isfinite(t)
            cut = pl[:, None, :] + t * dl
        out_lo = np.minimum(out_lo, np.where(ok, cut, np.inf).min(axis=2))
        out_hi = np.maximum(out_hi, np.where(ok, cut, -np.inf).max(axis=2))
    inside = (along[:, None, :] >= lo[:, :, None]) & (along[:, None, :] < hi[:, :, None])
    out_lo = np.minimum(out_lo, np.where(inside, lat[:, None, :], np.inf).min(axis=2))
    out_hi = np.maximum(out_hi, np.where(inside, lat[:, None, :], -np.inf).max(axis=2))
    miss = ~np.isfinite(out_lo)
    return np.where(miss, np.nan, out_lo), np.where(miss, np.nan, out_hi)


class BevAccumulator:
    """Keep the last ``n_scans`` painted scans; ``project`` grids them in the current vehicle frame."""

    def __init__(self, spec: BevGridSpec | None = None, n_scans: int = N_SCANS, colour_bins: int = COLOUR_BINS):
        if int(n_scans) != n_scans or n_scans < 1:
            raise ValueError(f"BevAccumulator: n_scans={n_scans!r}, expected an integer >= 1")
        if not 1 <= int(colour_bins) <= 255:
            raise ValueError(f"BevAccumulator: colour_bins={colour_bins!r}, expected 1..255")
        self.spec = spec or BevGridSpec()
        self.colour_bins = int(colour_bins)
        self.scans: deque[_Stored] = deque(maxlen=int(n_scans))
        self.origin: np.ndarray | None = None    # world xyz subtracted from stored points
        self.tile_width = self.spec.resolutions[-1]       # ours: lateral tiles one coarsest cell wide
        self.strip = 8 * self.tile_width                  # ours: 6.4 m strips: ~12 ranges per scan
        self.margin = self.spec.resolutions[-1]           # ours: culling polygon grown by a coarsest cell

    def __len__(self) -> int:
        return len(self.scans)

    def clear(self) -> None:
        self.scans.clear()
        self.origin = None

    def add(self, points_vehicle, intensity, T_world_vehicle, images=None, rgb=None) -> PaintedCloud:
        """Paint (from ``images`` [(RGB image, CameraModel)], or take ``rgb``) and store one scan.
        Returns the painted scan in the vehicle frame (NaN points dropped)."""
        pts = _points(points_vehicle, "BevAccumulator.add points_vehicle")
        inten = _intensity(intensity, len(pts), "BevAccumulator.add")
        t = pose_matrix(T_world_vehicle, "BevAccumulator.add T_world_vehicle")
        if rgb is not None:
            rgb = _rgb(rgb, len(pts), "BevAccumulator.add")
        keep = np.isfinite(pts).all(axis=1) & np.isfinite(inten)
        pts, inten = pts[keep], inten[keep]
        if rgb is not None:
            rgb = rgb[keep]
        elif images:
            rgb = paint_points(pts, images)
        painted = PaintedCloud(pts, inten, rgb)
        if self.origin is None:
            self.origin = t[:3, 3].copy()
        t_rel = t.copy()
        t_rel[:3, 3] -= self.origin
        world = pts.astype(np.float64) @ t_rel[:3, :3].T + t_rel[:3, 3]
        axis = t_rel[:2, 0] / max(np.linalg.norm(t_rel[:2, 0]), 1e-12)
        along = world[:, :2] @ axis
        lateral = world[:, :2] @ np.array([-axis[1], axis[0]])
        tile = (np.floor(along / self.strip).astype(np.int64) << 32) + \
            (np.floor(lateral / self.tile_width).astype(np.int64) + _LATERAL_OFFSET)
        # seen points first, each part in tile order: the unseen ones skip the colour histograms
        # at every project (a quarter of the points in the benchmark; more with fewer cameras)
        # (one sort: |strip| < 2**29, i.e. within 3.4e9 km of the origin, keeps |tile| < 2**61)
        n_seen, cb = 0, None
        if rgb is not None:
            bins_all = colour_to_bins(rgb, self.colour_bins)     # bin 0 = unseen
            unseen = bins_all[0] == 0
            n_seen = len(pts) - int(np.count_nonzero(unseen))
            order = np.argsort(tile + unseen.astype(np.int64) * _UNSEEN_OFFSET, kind="stable")
            cb = bins_all[:, order[:n_seen]] if n_seen else None
        else:
            order = np.argsort(tile, kind="stable")
        z = world[:, 2]
        self.scans.append(_Stored(np.ascontiguousarray(world[order], dtype=np.float32), inten[order], cb, axis,
                                  tile[order], (float(z.min()), float(z.max())) if len(z) else (0.0, 0.0), n_seen))
        return painted

    def _ranges(self, t_world_now: np.ndarray) -> list[list[tuple[int, int]]]:
        """Per stored scan, the index ranges of its tiles that the grid can reach. The grid's corners
        (grown by ``margin``) at the scan's lowest and highest z, mapped to the world and into the
        scan's (along, lateral) axes, span a convex polygon holding every point that can land in the
        grid; per strip of it, the lateral tiles it covers form one contiguous run of the sorted
        points in each of the seen and unseen parts (a range never spans both). Computed for all
        scans at once (one scan at a time cost ~6 ms a frame in numpy calls)."""
        sp, m = self.spec, self.margin
        cx = np.array([sp.forward + m, sp.forward + m, -sp.back - m, -sp.back - m])
        cy = np.array([sp.left + m, -sp.right - m, sp.left + m, -sp.right - m])
        rot, tr = t_world_now[:3, :3], t_world_now[:3, 3]
        z_range = np.array([s.z_range for s in self.scans])[:, :, None]          # (S, 2, 1)
        axis = np.array([s.axis for s in self.scans])                             # (S, 2)
        # world z of a grid corner is free (points at any height map onto it): choose the
        # vehicle-frame height h that puts the corner at world height zw
        if abs(rot[2, 2]) > 1e-6:
            h = (z_range - tr[2] - rot[2, 0] * cx - rot[2, 1] * cy) / rot[2, 2]  # (S, 2, 4)
        else:
            h = np.zeros(z_range.shape[:2] + cx.shape)
        wx = (rot[0, 0] * cx + rot[0, 1] * cy + rot[0, 2] * h + tr[0]).reshape(len(axis), -1)
        wy = (rot[1, 0] * cx + rot[1, 1] * cy + rot[1, 2] * h + tr[1]).reshape(len(axis), -1)
        along = wx * axis[:, :1] + wy * axis[:, 1:]
        lat = wy * axis[:, :1] - wx * axis[:, 1:]
        first_strip = np.floor(along.min(axis=1) / self.strip)
        n_strips = (np.floor(along.max(axis=1) / self.strip) - first_strip + 1).astype(np.int64)
        strips = first_strip[:, None] + np.arange(n_strips.max())[None, :]       # (S, J)
        lat_lo, lat_hi = _lateral_extent(along, lat, strips * self.strip, (strips + 1) * self.strip)
        ok = np.isfinite(lat_lo) & (np.arange(strips.shape[1])[None, :] < n_strips[:, None])
        strips = np.where(ok, strips, 0).astype(np.int64) << 32
        first = strips + np.floor(np.where(ok, lat_lo, 0) / self.tile_width).astype(np.int64) + _LATERAL_OFFSET
        last = strips + np.floor(np.where(ok, lat_hi, 0) / self.tile_width).astype(np.int64) + _LATERAL_OFFSET
        out = []
        for k, s in enumerate(self.scans):
            ranges: list[tuple[int, int]] = []
            for lo, hi in ((0, s.n_seen), (s.n_seen, len(s.tile))):
                if hi <= lo:
                    continue
                part = s.tile[lo:hi]
                starts = (np.searchsorted(part, first[k][ok[k]], "left") + lo).tolist()
                stops = (np.searchsorted(part, last[k][ok[k]], "right") + lo).tolist()
                merge_from = len(ranges)          # ranges of the other part are never merged with these
                for a, b in zip(starts, stops):
                    if b <= a:
                        continue
                    if len(ranges) > merge_from and ranges[-1][1] == a:
                        ranges[-1] = (ranges[-1][0], b)
                    else:
                        ranges.append((a, b))
            out.append(ranges)
        return out

    def project(self, T_world_vehicle_now) -> BevFrame:
        """Grid all stored scans in the vehicle frame at pose ``T_world_vehicle_now``."""
        t = pose_matrix(T_world_vehicle_now, "BevAccumulator.project T_world_vehicle_now")
        if self.origin is None:
            return _frame([], self.spec, self.colour_bins)
        t_rel = t.copy()
        t_rel[:3, 3] -= self.origin
        affine = grid_affine(self.spec, invert_pose(t_rel))
        pieces, rows = [], []
        for s, ranges in zip(self.scans, self._ranges(t_rel)):
            # views, not copies: the aggregation transforms each range straight into its chunk buffers
            for a, b in ranges:
                pieces.append(Piece(s.points[a:b], affine, s.intensity[a:b],
                                    s.colour_bins[:, a:b] if a < s.n_seen else None))
                rows.append(affine[0, :3] @ s.points[(a + b) // 2] + affine[0, 3])
        # region order: the ranges of all scans that cover the same grid rows one after another, so
        # the histogram lines they hit are still in cache (measured 1.3x faster colour scatter)
        order = np.argsort(rows, kind="stable") if rows else []
        return _frame([pieces[i] for i in order], self.spec, self.colour_bins)
