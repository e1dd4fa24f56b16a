"""The SDT input channel: distance from each BEV cell to the nearest SD-map centreline (thesis 4.3.2, 4.4.2).

"SDT is a distance transform where each pixel gives the distance to the road centerlines in the
SD prior map" (4.3.2; "OSM Distance Transform" in 4.4.2). The centrelines are drawn into the grid
padded by the clip distance (so lines just outside the grid still count), distance-transformed
and clipped. Unsigned metres, 0 on a centreline, never NaN.
"""

from __future__ import annotations

import cv2
import numpy as np

from src.data.maps.sd_map import SDMap
from src.runtime.bev_grid import BevGridSpec


def sd_distance(sd: SDMap, x: float, y: float, yaw: float, spec: BevGridSpec, clip_m: float) -> np.ndarray:
    """(H, W) float32 distance (m) from each finest cell centre to the SD centrelines, clipped at ``clip_m``."""
    h, w = spec.shape
    res = spec.resolution
    pad = int(np.ceil(clip_m / res)) + 1
    mask = np.full((h + 2 * pad, w + 2 * pad), 255, np.uint8)
    c, s = np.cos(yaw), np.sin(yaw)
    reach = np.hypot(max(spec.forward, spec.back), max(spec.left, spec.right)) + clip_m + 1.0
    lines = []
    for e in sd.edges:
        p = np.asarray(e.polyline, float) - (x, y)
        if np.min(np.hypot(p[:, 0], p[:, 1])) > reach + e.length:
            continue
        xv, yv = c * p[:, 0] + s * p[:, 1], -s * p[:, 0] + c * p[:, 1]    # world -> vehicle
        # cell (r, c) centre is at x = forward - (r + 0.5) res, y = left - (c + 0.5) res
        col = (spec.left - yv) / res - 0.5 + pad
        row = (spec.forward - xv) / res - 0.5 + pad
        lines.append(np.round(np.stack([col, row], 1) * 4).astype(np.int32))
    if lines:
        cv2.polylines(mask, lines, False, 0, thickness=1, lineType=cv2.LINE_8, shift=2)
    if (mask == 0).any():
        dist = cv2.distanceTransform(mask, cv2.DIST_L2, cv2.DIST_MASK_PRECISE) * res
    else:
        dist = np.full(mask.shape, clip_m, np.float32)
    return np.minimum(dist[pad:pad + h, pad:pad + w], clip_m).astype(np.float32)
