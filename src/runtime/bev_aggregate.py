"""Multi-resolution BEV aggregation of millions of points: mean intensity, minimum height, median colour (thesis 4.3.2).

"For the intensity feature, we use a mean aggregation, for the RGB features we choose the median
for outlier rejection, and for the height feature, we use the minimum." The BEV is computed "at
several resolutions", and each output cell takes "the highest resolution available cell".

Written by hand because no well-kept library does multi-resolution BEV aggregation with these
three statistics at this rate (40 scans x 130k points per frame on one core). How it is fast:

* Cell index in a few OpenCV passes (SIMD, no Python per point): ``cv2.transform`` maps the points
  straight to fractional (row + 1, col + 1) of the current grid (``bev_grid.grid_affine``),
  ``cv2.max/min`` clamp everything outside the extent onto a one-cell border, and a second
  ``cv2.transform`` of the floored pair gives the flat key row * (W + 2) + col exactly (float32
  holds integers to 2**24). The border cells are dropped at the end, so no per-point mask or
  compaction pass is needed (numpy elementwise passes over millions of points cost more than
  these: strided numpy access to (N, 2) arrays was measured 3-8x slower).
* Sums, counts and minima scattered per scan with ``np.add.at`` / ``np.minimum.at`` on int32 keys:
  numpy >= 1.25 has a fast path for ``ufunc.at`` when index and value dtypes match exactly (measured
  faster than ``np.bincount``, which casts keys to int64 and allocates an int64 result), and they
  accumulate straight into the grid, so no per-frame point buffer is built.
* The median colour from a histogram over (cell, colour bin), cell-major, with
  ``colour_bins`` equal bins per channel after bin 0 = "no camera saw it" (which also gives the point
  count, so no separate count pass is needed when colour is present). The middle rank of every cell
  is found at once by one ``np.searchsorted`` into the flat cumulative histogram (it is
  non-decreasing across cells), then interpolated linearly inside its bin. Error bound: the
  estimate and the lower middle value of the cell (the median for an odd count) lie in the same
  bin, so they differ by less than one bin width, 256 / colour_bins levels (8 for the default 32
  bins); when the two middle values share a bin the same holds for ``np.median``.
* Stored scans are sorted into bands across their heading and laterally within a band
  (``BevAccumulator``), so consecutive points hit the same few cells and the scatter passes stay
  in cache (measured ~1.5x faster than random order).
* Coarser levels are pooled from the finest (sums of counts and sums, min of minima, and the
  histograms of only those coarse cells that a finer level leaves without colour), never re-binned.

Level choice (documented per channel group): intensity and height come from the same lidar points,
so they share one level per cell, the finest whose cell holds any point (``BevFrame.resolution``);
colour exists only for points a camera saw, so R, G, B take their own level, the finest with any
coloured point (``BevFrame.colour_resolution``). Colour can therefore be missing, or coarser, where
intensity exists.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from src.runtime.bev_grid import BevGridSpec

COLOUR_BINS = 32   # ours: 8-level bins keep the median error < 8/255 and the histograms small


@dataclass
class Piece:
    """Points of one scan (or part of one) with the 3x4 ``grid_affine`` that takes them into the grid."""

    points: np.ndarray            # (n, 3) float32, C-contiguous, finite
    affine: np.ndarray            # (3, 4) float64
    intensity: np.ndarray         # (n,) float64
    colour_bins: np.ndarray | None = None   # (3, n) uint8: 0 = unseen, 1..COLOUR_BINS = colour bin + 1


@dataclass
class LevelStats:
    """Statistics on the finest grid (H, W): point count, intensity sum, minimum height (+inf empty) and,
    when any colour was given, per-channel histograms over the grid with its one-cell border,
    (3, (H + 2) * (W + 2), bins + 1) uint32, column 0 = unseen."""

    count: np.ndarray
    intensity_sum: np.ndarray
    height_min: np.ndarray
    colour_hist: np.ndarray | None
    n_points: int


def colour_to_bins(rgb: np.ndarray, bins: int = COLOUR_BINS) -> np.ndarray:
    """(n, 3) float colour in 0..255 (NaN = unseen) -> (3, n) uint8: 0 unseen, else 1 + bin index."""
    rgb = np.asarray(rgb, dtype=np.float32)
    seen = np.isfinite(rgb).all(axis=1)
    b = np.floor(np.clip(np.where(seen[:, None], rgb, 0.0), 0.0, 255.0) * (bins / 256.0)).astype(np.uint8) + 1
    b[~seen] = 0
    return np.ascontiguousarray(b.T)


def accumulate(pieces: list[Piece], spec: BevGridSpec, bins: int = COLOUR_BINS) -> LevelStats:
    """Bin all points of ``pieces`` into the finest grid (see the module docstring for how)."""
    h, w = spec.shape
    hp, wp = h + 2, w + 2
    ncell = hp * wp
    nb = bins + 1
    with_colour = any(p.colour_bins is not None for p in pieces)
    isum = np.zeros(ncell)
    height_min = np.full(ncell, np.inf, dtype=np.float32)
    count = np.zeros(ncell, dtype=np.uint32)
    hist = np.zeros((3, ncell * nb), dtype=np.uint32) if with_colour else None
    one = np.uint32(1)
    lo = (0.0, 0.0, 0.0, 0.0)
    hi = (float(h + 1), float(w + 1), 0.0, 0.0)
    key_row = np.array([[float(wp), 1.0, 0.0]])
    for p in pieces:
        if len(p.points) == 0:
            continue
        src = p.points.reshape(-1, 1, 3)
        rc = cv2.transform(src, np.vstack([p.affine[:2], np.zeros((1, 4))]))   # (row+1, col+1, 0)
        # clamp outside points onto the border rows/cols 0 and H+1 / W+1, then floor = cell
        cv2.max(rc, lo, dst=rc)
        cv2.min(rc, hi, dst=rc)
        np.floor(rc, out=rc)
        # int32 keys and exactly matching value dtypes keep numpy's ufunc.at on its fast path
        keys = cv2.transform(rc, key_row).reshape(-1).astype(np.int32)
        np.minimum.at(height_min, keys, cv2.transform(src, p.affine[2:3]).reshape(-1))
        np.add.at(isum, keys, p.intensity)
        if with_colour and p.colour_bins is not None:
            base = keys * np.int32(nb)
            ck = np.empty_like(base)
            for c in range(3):
                np.add.at(hist[c], np.add(base, p.colour_bins[c], out=ck, dtype=np.int32), one)
        else:
            np.add.at(count, keys, one)
    inner = (slice(1, -1), slice(1, -1))
    if with_colour:
        hist = hist.reshape(3, ncell, nb)
        count = count + hist[0].sum(axis=1, dtype=np.uint32)     # pieces without colour counted directly
    count = count.reshape(hp, wp)[inner].astype(np.int64)
    return LevelStats(count, isum.reshape(hp, wp)[inner], height_min.reshape(hp, wp)[inner], hist, int(count.sum()))


def _pool(a: np.ndarray, f: int, how: str) -> np.ndarray:
    """Pool the last two axes of ``a`` by f x f blocks (sum or min), as f*f strided ops (faster than
    reshape reductions over inner axes)."""
    op = np.minimum if how == "min" else np.add
    out = None
    for i in range(f):
        for j in range(f):
            part = a[..., i::f, j::f]
            out = part.copy() if out is None else op(out, part, out=out)
    return out


def _upsample(a: np.ndarray, f: int) -> np.ndarray:
    return a if f == 1 else np.repeat(np.repeat(a, f, axis=-2), f, axis=-1)


def row_totals(hist: np.ndarray, rows: np.ndarray, total: np.ndarray | None = None):
    """For histogram rows: points in all earlier rows, unseen points, seen points (int64). The same for
    the three colour channels, since a point is seen in all of them or in none. ``total`` = the
    row sums when already known."""
    total = hist.sum(axis=1, dtype=np.int64) if total is None else total
    before = np.cumsum(total) - total
    unseen = hist[:, 0].astype(np.int64)
    return before[rows], unseen[rows], (total - unseen)[rows]


def hist_median(hist: np.ndarray, rows: np.ndarray | None = None, bins: int = COLOUR_BINS,
                totals: tuple | None = None) -> np.ndarray:
    """Interpolated median colour of histogram rows. ``hist`` (N, bins + 1) uint32 counts, column 0 =
    unseen; ``rows`` the rows wanted (default all), each with at least one seen point; ``totals`` =
    ``row_totals(hist, rows)`` when already known. Bin b (column b + 1) holds the integer levels
    [b w, (b + 1) w - 1], w = 256 / bins, spread over [b w - 0.5, (b + 1) w - 0.5)."""
    nb = bins + 1
    width = 256.0 / bins
    rows = np.arange(len(hist)) if rows is None else np.asarray(rows)
    before_row, unseen, n = row_totals(hist, rows) if totals is None else totals
    # uint32 in the big arrays: half the memory traffic of int64, and totals stay < 2**32
    flat = np.cumsum(hist.reshape(-1), dtype=np.uint32)     # non-decreasing across rows too
    query = (before_row + unseen + (n - 1) // 2).astype(np.uint32)
    pos = np.searchsorted(flat, query, side="right")
    b = pos - rows.astype(np.int64) * nb - 1                # colour bin holding the lower middle value
    in_bin = hist.reshape(-1)[pos].astype(np.int64)
    below = flat[pos - 1].astype(np.int64) - before_row - unseen   # seen points in lower bins
    target = (n - 1) / 2.0                                  # 0-based rank of the median
    return ((b + (target - below + 0.5) / in_bin) * width - 0.5).astype(np.float32)


def _children_hist(hist: np.ndarray, cells: np.ndarray, f: int, wp: int) -> np.ndarray:
    """Sum the finest-grid histogram rows of the f x f children of coarse cells (ri, ci) -> (m, nb)."""
    ri, ci = cells
    out = None
    for i in range(f):
        for j in range(f):
            idx = (ri * f + i + 1) * wp + (ci * f + j + 1)
            out = hist[idx].copy() if out is None else np.add(out, hist[idx], out=out)
    return out


def combine_levels(stats: LevelStats, spec: BevGridSpec, bins: int = COLOUR_BINS):
    """Per output cell, the finest level with data: returns channels (5, H, W) float32 (NaN = none),
    resolution (H, W) and colour_resolution (H, W) float32 in metres (NaN = none)."""
    h, w = spec.shape
    wp = w + 2
    out = np.full((5, h, w), np.nan, dtype=np.float32)
    res = np.full((h, w), np.nan, dtype=np.float32)
    cres = np.full((h, w), np.nan, dtype=np.float32)
    lidar_need = np.ones((h, w), dtype=bool)
    hist = stats.colour_hist
    colour_need = np.ones((h, w), dtype=bool) if hist is not None else np.zeros((h, w), dtype=bool)
    count, isum, zmin = stats.count, stats.intensity_sum, stats.height_min
    seen = None
    if hist is not None:    # coloured points per cell (pieces given without colour are not in the histogram)
        in_hist = hist[0].sum(axis=1, dtype=np.int64)
        seen = (in_hist - hist[0][:, 0]).reshape(h + 2, wp)[1:-1, 1:-1]
    prev_f = 1
    for level, f in enumerate(spec.factors()):
        if not lidar_need.any() and not colour_need.any():
            break
        if f != prev_f:
            r = f // prev_f
            count, isum, zmin = _pool(count, r, "sum"), _pool(isum, r, "sum"), _pool(zmin, r, "min")
            seen = _pool(seen, r, "sum") if seen is not None else None
            prev_f = f
        need_here = _pool(lidar_need, f, "sum") > 0 if f > 1 else lidar_need
        take = need_here & (count > 0)
        if take.any():
            fill = _upsample(take, f) & lidar_need
            mean = np.divide(isum, count, out=np.full(count.shape, np.nan), where=take)
            out[0][fill] = _upsample(mean.astype(np.float32), f)[fill]
            out[1][fill] = _upsample(zmin, f)[fill]
            res[fill] = spec.resolutions[level]
            lidar_need &= ~fill
        if colour_need.any():
            cneed = _pool(colour_need, f, "sum") > 0 if f > 1 else colour_need
            ctake = cneed & (seen > 0)
            if ctake.any():
                cells = np.nonzero(ctake)
                fill = _upsample(ctake, f) & colour_need
                if f == 1:
                    rows = (cells[0] + 1) * wp + cells[1] + 1
                    totals = row_totals(hist[0], rows, in_hist)
                for c in range(3):
                    med = np.full(ctake.shape, np.nan, dtype=np.float32)
                    if f == 1:
                        med[cells] = hist_median(hist[c], rows, bins, totals)
                    else:
                        med[cells] = hist_median(_children_hist(hist[c], cells, f, wp), None, bins)
                    out[2 + c][fill] = _upsample(med, f)[fill]
                cres[fill] = spec.resolutions[level]
                colour_need &= ~fill
    return out, res, cres
