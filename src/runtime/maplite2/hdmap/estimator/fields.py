"""The frame's distance-transform fields as the HD map estimator samples them (thesis 4.3.3, "Belief Update").

Per frame the estimator reads three fields on the BEV grid (src.maps.hd_raster's convention,
centred on the vehicle pose): the signed transform E of the drivable region (road, intersection
and lane-line cells; computed here, src.runtime.maplite2.distance_transforms), the intersection
transform and the lane-line transform, the last blurred (``line_blur_m``) so that its ridge is
smooth for the optimiser. ``FieldSampler`` looks them up bilinearly at map points, with the
gradient in (col, row), NaN off the grid or where the frame has no data. ``check_frame`` says
what is wrong with a frame's input, or "".
"""

from __future__ import annotations

import cv2
import numpy as np

from src.runtime.maplite2.distance_transforms import signed_distance_transform

CLASSES = ("road", "intersection", "lane_line")
EDGE, INTER, LINES = range(3)        # fields sampled: road-region edge E, intersection SDT, lane-line SDT


class FieldGrid:
    """The frame's three sampled fields (E, SDT_intersection, SDT_lane_line) and the map -> pixel map."""

    def __init__(self, dts: dict, resolution: float, pose: np.ndarray, delta_max: float, line_blur_px: float = 0.0):
        road, inter, line = (np.asarray(dts[k], dtype=np.float64) for k in CLASSES)
        self.shape = road.shape
        valid = np.isfinite(road) & np.isfinite(inter) & np.isfinite(line)
        drivable = valid & ((road > 0) | (inter > 0) | (line > 0))
        self.n_valid = int(valid.sum())
        edge = signed_distance_transform(drivable, valid, resolution, delta_max) if self.n_valid else road
        if line_blur_px > 0 and self.n_valid:
            # NaN stays NaN: blur the filled field, then restore the holes
            filled = np.where(np.isfinite(line), line, -delta_max).astype(np.float32)
            line = np.where(np.isfinite(line), cv2.GaussianBlur(filled, (0, 0), line_blur_px), np.nan)
        self.fields = np.stack([edge, inter, line])
        self.flat = self.fields.reshape(3, -1)
        h, w = self.shape
        x, y, yaw = pose
        c, s = np.cos(yaw), np.sin(yaw)
        # (col, row) = A p + b: hd_raster.world_to_pixel
        self.A = np.array([[s, -c], [-c, -s]]) / resolution
        self.b = np.array([w / 2 - 0.5, h / 2 - 0.5]) - self.A @ np.array([x, y])

    def pixels(self, pts: np.ndarray) -> np.ndarray:
        return pts @ self.A.T + self.b


def _bilinear(flat: np.ndarray, w: int, fid, c0, r0, fc, fr):
    i00 = fid * flat.shape[1] + r0 * w + c0
    fl = flat.ravel()
    v00, v01, v10, v11 = fl[i00], fl[i00 + 1], fl[i00 + w], fl[i00 + w + 1]
    top = v00 + fc * (v01 - v00)
    bot = v10 + fc * (v11 - v10)
    val = top + fr * (bot - top)
    dcol = (1 - fr) * (v01 - v00) + fr * (v11 - v10)
    drow = bot - top
    return val, dcol, drow


class FieldSampler:
    """Vectorised bilinear lookup of the frame's fields; NaN off the grid (with margin) or off the data."""

    def __init__(self, grid: FieldGrid):
        self.grid = grid
        self.h, self.w = grid.shape

    def __call__(self, fid: np.ndarray, cr: np.ndarray, margin_px: float = 0.0):
        col, row = cr[..., 0], cr[..., 1]
        h, w = self.h, self.w
        inside = (col >= margin_px) & (col <= w - 1 - margin_px) & (row >= margin_px) & (row <= h - 1 - margin_px)
        c0 = np.clip(np.floor(np.nan_to_num(col)), 0, w - 2).astype(np.int64)
        r0 = np.clip(np.floor(np.nan_to_num(row)), 0, h - 2).astype(np.int64)
        fc, fr = np.clip(col - c0, 0, 1), np.clip(row - r0, 0, 1)
        val, dcol, drow = _bilinear(self.grid.flat, w, fid, c0, r0, fc, fr)
        bad = ~inside | ~np.isfinite(val)
        val = np.where(bad, np.nan, val)
        return val, np.where(bad, 0.0, dcol), np.where(bad, 0.0, drow)


def check_frame(dts, resolution, pose) -> str:
    if not isinstance(dts, dict):
        return f"dts: {type(dts).__name__}; expected a dict with keys {list(CLASSES)}"
    missing = [k for k in CLASSES if k not in dts]
    if missing:
        return f"dts: missing keys {missing}; expected {list(CLASSES)} (signed distance transforms, metres)"
    shapes = {}
    for k in CLASSES:
        try:
            a = np.asarray(dts[k], dtype=np.float64)
        except (TypeError, ValueError):
            return f"dts[{k!r}]: not numeric; expected an (H, W) float array"
        shapes[k] = a.shape
        if a.ndim != 2 or min(a.shape) < 2:
            return f"dts[{k!r}]: shape {a.shape}; expected (H, W) with H, W >= 2"
    if len(set(shapes.values())) != 1:
        return f"dts: shapes {shapes}; expected one (H, W) for every class"
    try:
        r = float(resolution)
    except (TypeError, ValueError):
        return f"resolution: {resolution!r}; expected metres per cell > 0"
    if not (np.isfinite(r) and r > 0):
        return f"resolution: {resolution!r}; expected metres per cell > 0"
    try:
        q = np.asarray(pose, dtype=np.float64)
    except (TypeError, ValueError):
        return f"pose: {pose!r}; expected (x, y, yaw)"
    if q.shape != (3,) or not np.all(np.isfinite(q)):
        return f"pose: shape {q.shape}; expected finite (x, y, yaw) in the SD map's frame"
    return ""
