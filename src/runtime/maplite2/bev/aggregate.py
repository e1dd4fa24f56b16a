"""Multi-resolution BEV aggregation of millions of points: mean intensity, minimum height, median colour (thesis 4.3.2).

"For the intensity feature, we use a mean aggregation, for the RGB features we choose the median
for outlier rejection, and for the height feature, we use the minimum." The BEV is computed "at
several resolutions", and each output cell takes "the highest resolution available cell".

Written by hand because no well-kept library does multi-resolution BEV aggregation with these
three statistics at this rate (40 scans x 130k points per frame on one core; goal, ours: <= 100 ms).
Every statistic is exact per point (no pre-aggregation); how it is fast:

* Points go through in chunks of ``CHUNK`` points whose buffers stay near L2. ``cv2.transform``
  writes each piece's (row + 1, col + 1, z) in the current grid (``grid.grid_affine``) straight
  into the chunk buffer (no gathered copy of the points; the 3x3 + shift transform is OpenCV's SIMD
  path), ``cv2.max/min`` clamp rows and columns outside the extent onto a one-cell border (z left
  alone), and ``cv2.transform`` of the floored triple gives the flat key row * (W + 2) + col exactly
  (float32 holds integers to 2**24). The border cells are dropped at the end, so no per-point mask
  or compaction pass is needed.
* Sums, counts and minima scattered with ``np.add.at`` / ``np.minimum.at`` on int32 keys: numpy
  >= 1.25 has a fast path for ``ufunc.at`` when index and value dtypes match exactly; the intensity
  is summed straight from each piece's own array.
* The median colour from per-channel histograms over (cell, colour bin), cell-major, with
  ``colour_bins`` equal bins per channel after bin 0 = "no camera saw it" (which also gives the point
  count, so no separate count pass is needed when colour is present). They hold float32 counts,
  exact while the frame has fewer than 2**24 coloured points (float64 otherwise), so the medians
  need no conversion: per block of rows, cumulative counts are built bin by bin with vector adds,
  the bin of the middle rank is the number of cumulative counts at or below it (counted as uint8),
  and the value is interpolated linearly inside that bin (``hist_median``).
  Error bound: the estimate and the lower middle value of the cell (the median for an odd count)
  lie in the same bin, so they differ by less than one bin width, 256 / colour_bins levels (8 for
  the default 32 bins); when the two middle values share a bin the same holds for ``np.median``.
* ``BevAccumulator`` hands over its stored scans as tile ranges in region order (the ranges of all
  scans that cover the same grid rows one after another), so the histogram lines a range hits are
  still in cache for the next scan's range. It stores the points no camera saw apart from the seen
  ones and hands them over as pieces without colour, so they are only counted.
* Coarser levels are pooled from the finest (sums of counts and sums, min of minima, and the
  histograms of only those coarse cells that a finer level leaves without colour), never re-binned.

Level choice (documented per channel group): intensity and height come from the same lidar points,
so they share one level per cell, the finest whose cell holds any point (``BevFrame.resolution``);
colour exists only for points a camera saw, so R, G, B take their own level, the finest with any
coloured point (``BevFrame.colour_resolution``). Colour can therefore be missing, or coarser, where
intensity exists.

Measurements (what each choice gained, what was tried and rejected): experiments/README.md,
"BEV aggregation: design measurements".
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from src.runtime.maplite2.bev.grid import BevGridSpec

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
    when any colour was given, coloured points per cell, the per-channel median colour (3, H, W)
    (NaN where no coloured point) and the per-channel histograms over the grid with its one-cell
    border, (3, (H + 2) * (W + 2), bins + 1) float32 (float64 from 2**24 coloured points) exact
    counts, column 0 = unseen, for pooling coarser levels."""

    count: np.ndarray
    intensity_sum: np.ndarray
    height_min: np.ndarray
    colour_hist: np.ndarray | None
    n_points: int
    seen: np.ndarray | None = None
    colour_median: np.ndarray | None = None


def colour_to_bins(rgb: np.ndarray, bins: int = COLOUR_BINS) -> np.ndarray:
    """(n, 3) float colour in 0..255 (NaN = unseen) -> (3, n) uint8: 0 unseen, else 1 + bin index."""
    rgb = np.asarray(rgb, dtype=np.float32)
    seen = np.isfinite(rgb).all(axis=1)
    b = np.floor(np.clip(np.where(seen[:, None], rgb, 0.0), 0.0, 255.0) * (bins / 256.0)).astype(np.uint8) + 1
    b[~seen] = 0
    return np.ascontiguousarray(b.T)


CHUNK = 1 << 16   # ours: points per pass; the chunk buffers (~2.7 MB) stay near L2 between the passes
FLOAT32_EXACT = 2 ** 24   # float32 holds every integer count below this


class _Chunk:
    """Buffers for one pass over up to ``n`` points: ``cv2.transform`` writes each piece's
    (row + 1, col + 1, z) straight into ``rcz`` (no gathered copy of the points); colour bins are
    copied in; intensity is read from the pieces themselves (``segments``)."""

    def __init__(self, n: int, colour: bool):
        self.rcz = np.empty((n, 1, 3), np.float32)
        self.cell = np.empty((n, 1, 3), np.float32)
        self.keyf = np.empty((n, 1, 1), np.float32)
        self.keys = np.empty(n, np.int32)
        self.cb = np.empty((3, n), np.uint8) if colour else None
        self.base = np.empty(n, np.int32) if colour else None
        self.ck = np.empty(n, np.int32) if colour else None
        self.segments: list[tuple[int, np.ndarray]] = []     # (start in the chunk, intensity view)


def accumulate(pieces: list[Piece], spec: BevGridSpec, bins: int = COLOUR_BINS) -> LevelStats:
    """Bin all points of ``pieces`` into the finest grid (see the module docstring for how)."""
    h, w = spec.shape
    hp, wp = h + 2, w + 2
    ncell = hp * wp
    nb = bins + 1
    coloured = [p for p in pieces if len(p.points) and p.colour_bins is not None]
    plain = [p for p in pieces if len(p.points) and p.colour_bins is None]
    isum = np.zeros(ncell)
    height_min = np.full(ncell, np.inf, dtype=np.float32)
    count = np.zeros(ncell, dtype=np.uint32)
    # float histograms: the medians need no conversion, and they are exact while every count stays
    # below 2**24 (float32) or 2**53 (float64); numpy's ufunc.at fast path is as fast as for uint32
    n_col = sum(len(p.points) for p in coloured)
    hdt = np.float32 if n_col < FLOAT32_EXACT else np.float64
    hist = np.zeros((3, ncell * nb), dtype=hdt) if coloured else None
    one, hone = np.uint32(1), hdt(1)
    big = float(np.finfo(np.float32).max)
    lo = (0.0, 0.0, -big, 0.0)
    hi = (float(h + 1), float(w + 1), big, 0.0)
    key_row = np.array([[float(wp), 1.0, 0.0]])
    n_all = sum(len(p.points) for p in pieces)
    buf = _Chunk(min(CHUNK, max(n_all, 1)), bool(coloured))

    def flush(n: int, colour: bool) -> None:
        rcz = buf.rcz[:n]
        # clamp outside points onto the border rows/cols 0 and H+1 / W+1 (z untouched), floor = cell
        cv2.max(rcz, lo, dst=rcz)
        cv2.min(rcz, hi, dst=rcz)
        cell = np.floor(rcz, out=buf.cell[:n])
        # int32 keys and exactly matching value dtypes keep numpy's ufunc.at on its fast path
        keys = buf.keys[:n]
        np.copyto(keys, cv2.transform(cell, key_row, dst=buf.keyf[:n]).reshape(-1), casting="unsafe")
        np.minimum.at(height_min, keys, rcz[:, 0, 2])      # strided z: as fast as contiguous (measured)
        ends = [a for a, _ in buf.segments[1:]] + [n]
        for (a, inten), b in zip(buf.segments, ends):
            np.add.at(isum, keys[a:b], inten)
        buf.segments.clear()
        if colour:
            base, ck = np.multiply(keys, np.int32(nb), out=buf.base[:n]), buf.ck[:n]
            for c in range(3):
                np.add.at(hist[c], np.add(base, buf.cb[c, :n], out=ck, dtype=np.int32), hone)
        else:
            np.add.at(count, keys, one)

    for group, colour in ((coloured, True), (plain, False)):
        filled = 0
        for p in group:
            # float32 C-contiguous points, so cv2.transform fills the given buffer instead of a new one
            pts = np.ascontiguousarray(p.points, dtype=np.float32).reshape(-1, 1, 3)
            inten = np.asarray(p.intensity, dtype=np.float64)
            a, n = 0, len(pts)
            while a < n:
                k = min(n - a, len(buf.keys) - filled)
                dst = buf.rcz[filled:filled + k]
                out = cv2.transform(pts[a:a + k], p.affine, dst=dst)
                if out is not dst:      # never seen (OpenCV returns the dst it filled); guards the in-place contract
                    dst[...] = out.reshape(dst.shape)
                buf.segments.append((filled, inten[a:a + k]))
                if colour:
                    buf.cb[:, filled:filled + k] = p.colour_bins[:, a:a + k]
                filled += k
                a += k
                if filled == len(buf.keys):
                    flush(filled, colour)
                    filled = 0
        if filled:
            flush(filled, colour)
    inner = (slice(1, -1), slice(1, -1))
    seen = median = None
    if coloured:
        hist = hist.reshape(3, ncell, nb)
        median = np.empty((3, ncell), np.float32)
        for c in range(3):
            median[c], n_seen = hist_median(hist[c], bins)      # n_seen: the same for all three
        # pieces without colour were counted directly
        count = count + (n_seen + hist[0, :, 0].astype(np.int64)).astype(np.uint32)
        seen = n_seen.reshape(hp, wp)[inner]
        median = median.reshape(3, hp, wp)[(slice(None),) + inner]
    count = count.reshape(hp, wp)[inner].astype(np.int64)
    return LevelStats(count, isum.reshape(hp, wp)[inner], height_min.reshape(hp, wp)[inner], hist,
                      int(count.sum()), seen, median)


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


_MEDIAN_BLOCK = 4096   # ours: histogram rows per step; a block's cumulative counts (0.5 MB) stay in L2


def hist_median(hist: np.ndarray, bins: int = COLOUR_BINS):
    """Interpolated median colour of every histogram row. ``hist`` (N, bins + 1) float32 / float64
    counts (exact integers), column 0 = unseen. Returns the median (N,) float32 (NaN for rows without
    a seen point) and the seen count (N,) int64. Bin b (column b + 1) holds the integer levels
    [b w, (b + 1) w - 1], w = 256 / bins, spread over [b w - 0.5, (b + 1) w - 0.5).

    Per block of rows the cumulative counts are built bin by bin as (bins, rows) arrays, so every
    step is one vector add over the block (numpy's cumsum along a short axis is a scalar loop, and
    a BLAS matmul with a triangular matrix, as fast single-threaded, spawned OpenBLAS threads that
    made it 4-20x slower in CPU time on the busy 2-core machine); the bin of the lower middle value
    (0-based rank (n - 1) // 2) is the number of cumulative counts at or below that rank. Exact,
    because every row total stays below 2**24 in float32 (``accumulate`` picks float64 otherwise).
    The estimate is the same float64 expression as interpolating in a flat cumulative histogram."""
    width = 256.0 / bins
    n_rows, nb = hist.shape
    flat_hist = np.ascontiguousarray(hist).reshape(-1)
    out = np.empty(n_rows, np.float32)
    seen = np.empty(n_rows, np.int64)
    block = min(_MEDIAN_BLOCK, n_rows)
    cum_buf = np.empty((bins, block), hist.dtype)
    le_buf = np.empty((bins, block), bool)
    for a in range(0, n_rows, _MEDIAN_BLOCK):
        cnt = hist[a:a + _MEDIAN_BLOCK, 1:]
        m = len(cnt)
        rows = np.arange(m)
        cum = cum_buf[:, :m]
        cum[0] = cnt[:, 0]
        for j in range(1, bins):
            np.add(cum[j - 1], cnt[:, j], out=cum[j])
        n = cum[-1].astype(np.int64)
        le = np.less_equal(cum, ((n - 1) // 2).astype(hist.dtype), out=le_buf[:, :m])
        # the count of True per column, summed as uint8 (bins <= 255): 15x faster than a bool sum,
        # which casts every element to int64
        b = le.view(np.uint8).sum(axis=0, dtype=np.uint8).astype(np.intp)   # <= bins - 1 when n > 0
        in_bin = flat_hist[(a + rows) * nb + 1 + b].astype(np.float64)
        below = cum_buf.reshape(-1)[b * block + rows].astype(np.float64) - in_bin   # seen points in lower bins
        target = (n - 1) / 2.0                                           # 0-based rank of the median
        with np.errstate(divide="ignore", invalid="ignore"):
            est = ((b + (target - below + 0.5) / in_bin) * width - 0.5).astype(np.float32)
        est[n == 0] = np.nan
        out[a:a + len(cnt)] = est
        seen[a:a + len(cnt)] = n
    return out, seen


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
    seen = stats.seen     # coloured points per cell (pieces given without colour are not in the histogram)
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
            # np.copyto(where=) rather than boolean-mask assignment: the same values, no compaction
            fill = _upsample(take, f) & lidar_need
            mean = np.divide(isum, count, out=np.full(count.shape, np.nan), where=take)
            np.copyto(out[0], _upsample(mean.astype(np.float32), f), where=fill)
            np.copyto(out[1], _upsample(zmin, f), where=fill)
            np.copyto(res, np.float32(spec.resolutions[level]), where=fill)
            lidar_need &= ~fill
        if colour_need.any():
            cneed = _pool(colour_need, f, "sum") > 0 if f > 1 else colour_need
            ctake = cneed & (seen > 0)
            if ctake.any():
                fill = _upsample(ctake, f) & colour_need
                if f == 1:                     # the finest medians come with the aggregation
                    np.copyto(out[2:], stats.colour_median, where=fill)
                else:
                    cells = np.nonzero(ctake)
                    for c in range(3):
                        med = np.full(ctake.shape, np.nan, dtype=np.float32)
                        med[cells] = hist_median(_children_hist(hist[c], cells, f, wp), bins)[0]
                        np.copyto(out[2 + c], _upsample(med, f), where=fill)
                np.copyto(cres, np.float32(spec.resolutions[level]), where=fill)
                colour_need &= ~fill
    return out, res, cres
