"""Occlusion-aware signed Euclidean distance transforms of BEV class masks (thesis 4.3.2, "Signed Distance Transform").

The thesis: DT(f) is 0 on the background (f = 0) and the Euclidean distance to the nearest
background cell on the foreground; the signed transform is SDT = DT(f) - DT(1 - f), positive
inside the class (distance to its edge), negative outside (distance to the class). Treating
missing (occluded, out-of-range) cells as background would put spurious edges along every hole,
so "we use an indicator function to generate the forward distance transform treating the missing
data as foreground and add the negative inverse distance transform treating the missing values as
background":

    forward  = DT(f OR missing)            zeros = valid background cells
    inverse  = DT((1 - f) OR missing)      zeros = valid foreground cells ("missing as background"
                                           of the class: in the inverse image it is never a target)
    SDT      = min(forward, delta_max) - min(inverse, delta_max), in metres (cells x resolution)

so every distance is to valid data only, and a class region cut by a missing band keeps the
distances to its real boundary. Values are clipped at ``delta_max`` (thesis 4.3.3 uses 10 m:
the update's likelihood 1 - delta / delta_max is zero beyond it). Missing cells are not
measurements: by default they are NaN (``missing="nan"``); ``missing="distance"`` gives them the
same formula (distance to valid background minus distance to valid foreground), NaN where no
valid cell lies within delta_max.

Exact L2 distance by OpenCV's ``cv2.distanceTransform(DIST_L2, DIST_MASK_PRECISE)``, which at
512 x 512 is 2-2.5x faster than ``scipy.ndimage.distance_transform_edt`` on one core
(experiments/bench_bev_projection.py). Because of the clip, with ``missing="nan"`` only the
bounding box of the class's valid cells grown by delta_max + 1 cell needs a transform: every
valid cell outside it is farther than delta_max from the class and gets -delta_max directly.
numpy + OpenCV only.
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy import ndimage

DELTA_MAX_M = 10.0    # thesis 4.3.3: delta_max = 10 m
N_CLASSES = 4         # thesis 4.3.2: background, road, intersection, lane line
_MISSING = ("nan", "distance")
BACKENDS = ("cv2", "scipy")   # both exact L2; cv2 is the faster one (the bench measures both)


def _edt(nonzero: np.ndarray, backend: str = "cv2") -> np.ndarray:
    """Exact Euclidean distance (cells) of every nonzero cell to the nearest zero cell; +inf if none."""
    if nonzero.all():
        return np.full(nonzero.shape, np.inf, dtype=np.float32)
    if backend == "scipy":
        return ndimage.distance_transform_edt(nonzero).astype(np.float32)
    return cv2.distanceTransform(nonzero.view(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)


def _check(mask, valid, resolution, delta_max, missing, backend, name="mask"):
    m = np.asarray(mask)
    v = np.asarray(valid)
    if m.ndim != 2:
        raise ValueError(f"{name}: shape {m.shape}, expected a 2-D (H, W) image")
    if v.shape != m.shape:
        raise ValueError(f"valid: shape {v.shape}, expected {m.shape} to match {name}")
    if v.dtype != bool:
        raise ValueError(f"valid: dtype {v.dtype}, expected bool (True where the BEV has data)")
    if not (np.isfinite(resolution) and resolution > 0):
        raise ValueError(f"resolution={resolution!r}: expected metres per cell > 0")
    if not (np.isfinite(delta_max) and delta_max > 0):
        raise ValueError(f"delta_max={delta_max!r}: expected metres > 0")
    if missing not in _MISSING:
        raise ValueError(f"missing={missing!r}: expected one of {_MISSING}")
    if backend not in BACKENDS:
        raise ValueError(f"backend={backend!r}: expected one of {BACKENDS}")
    return m, v


def _sdt(fg: np.ndarray, valid: np.ndarray, resolution: float, delta_max: float, missing: str,
         backend: str = "cv2", out: np.ndarray | None = None) -> np.ndarray:
    """fg, valid: (H, W) bool (fg only read where valid). Writes and returns (H, W) float32 metres."""
    h, w = fg.shape
    clip = np.float32(delta_max / resolution)
    out = np.empty((h, w), dtype=np.float32) if out is None else out
    out.fill(np.nan)
    fg_valid = fg & valid
    any_rows = fg_valid.any(axis=1)
    if not any_rows.any():
        if missing == "nan" or not valid.any():
            np.copyto(out, -np.float32(delta_max), where=valid)
            return out
    if missing == "nan":
        rows, cols = np.flatnonzero(any_rows), np.flatnonzero(fg_valid.any(axis=0))
        grow = int(np.ceil(clip)) + 1
        r0, r1 = max(rows[0] - grow, 0), min(rows[-1] + grow + 1, h)
        c0, c1 = max(cols[0] - grow, 0), min(cols[-1] + grow + 1, w)
        np.copyto(out, -np.float32(delta_max), where=valid)
    else:
        r0, r1, c0, c1 = 0, h, 0, w
    box = (slice(r0, r1), slice(c0, c1))
    f, v = fg_valid[box], valid[box]
    forward = _edt(np.ascontiguousarray(f | ~v), backend)
    inverse = _edt(np.ascontiguousarray(~f), backend)          # ~(fg & valid) = (1 - f) OR missing
    np.minimum(forward, clip, out=forward)
    np.minimum(inverse, clip, out=inverse)
    if missing == "nan":
        far = ~v
    else:
        far = (forward >= clip) & (inverse >= clip)              # no valid cell within delta_max
    np.subtract(forward, inverse, out=forward)
    forward *= np.float32(resolution)
    forward[far] = np.nan
    out[box] = forward
    return out


def signed_distance_transform(mask, valid, resolution: float = 0.2, delta_max: float = DELTA_MAX_M,
                              missing: str = "nan", backend: str = "cv2") -> np.ndarray:
    """(H, W) bool class mask and validity -> (H, W) float32 occlusion-aware SDT in metres, in
    [-delta_max, delta_max]: > 0 inside the class (distance to its edge), < 0 outside."""
    m, v = _check(mask, valid, resolution, delta_max, missing, backend)
    return _sdt(m.astype(bool), v, float(resolution), float(delta_max), missing, backend)


def class_distance_transforms(labels, valid, n_classes: int = N_CLASSES, resolution: float = 0.2,
                              delta_max: float = DELTA_MAX_M, classes=None, missing: str = "nan",
                              backend: str = "cv2") -> np.ndarray:
    """(H, W) int labels in 0..n_classes-1 (read only where ``valid``) -> (C, H, W) float32 SDTs, one per
    class in ``classes`` (default all n_classes; the thesis keeps road, intersection, lane line = 1, 2, 3)."""
    lab, v = _check(labels, valid, resolution, delta_max, missing, backend, name="labels")
    if not np.issubdtype(lab.dtype, np.integer):
        raise ValueError(f"labels: dtype {lab.dtype}, expected integer class ids 0..{n_classes - 1}")
    if v.any() and (lab.min() < 0 or lab.max() >= n_classes):     # cheap whole-image test first
        lo, hi = int(lab[v].min()), int(lab[v].max())
        if lo < 0 or hi >= n_classes:
            raise ValueError(f"labels: values {lo}..{hi} at valid cells, expected class ids 0..{n_classes - 1}")
    classes = tuple(range(n_classes)) if classes is None else tuple(int(c) for c in classes)
    if any(c < 0 or c >= n_classes for c in classes):
        raise ValueError(f"classes={classes}: expected ids in 0..{n_classes - 1}")
    out = np.empty((len(classes), *lab.shape), dtype=np.float32)
    for i, c in enumerate(classes):
        _sdt(lab == c, v, float(resolution), float(delta_max), missing, backend, out=out[i])
    return out
