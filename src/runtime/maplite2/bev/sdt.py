"""The SDT input channel of the BEV segmenter: distance from each BEV cell to the SD map's centrelines (thesis 4.3.2, 4.4.2).

"SDT is a distance transform where each pixel gives the distance to the road centerlines in the
SD prior map" (4.3.2; "OSM Distance Transform" in 4.4.2). Car-side code: the MapLite 2.0 pipeline
(src/runtime/maplite2/pipeline.py) computes it per frame, and the BEV world (src/sim/bev) uses the
same function for its frames, so training and the car see the same channel.
"""

from __future__ import annotations

import cv2
import numpy as np

from src.maps.sd_map import SDMap
from src.runtime.maplite2.bev.grid import BevGridSpec


def sd_distance_channel(sd: SDMap, pose, spec: BevGridSpec, clip_m: float) -> np.ndarray:
    """(H, W) float32 distance (m) from each finest cell centre to the SD centrelines, clipped at ``clip_m``,
    the vehicle at ``pose`` = (x, y, yaw) in the SD map frame. Unsigned, 0 on a centreline, never NaN.

    The centrelines are drawn (OpenCV, 1/4-cell fixed point) into the grid padded by the clip, so
    that a line just outside the grid still counts, then distance-transformed (exact L2)."""
    x, y, yaw = (float(v) for v in pose)
    h, w = spec.shape
    res = spec.resolution
    pad = int(np.ceil(clip_m / res)) + 1
    mask = np.full((h + 2 * pad, w + 2 * pad), 255, np.uint8)
    c, s = np.cos(yaw), np.sin(yaw)
    reach = np.hypot(max(spec.forward, spec.back), max(spec.left, spec.right)) + clip_m + 1.0
    lines = []
    for e in sd.edges:
        p = np.asarray(e.polyline, float) - (x, y)
        if np.min(np.hypot(p[:, 0], p[:, 1])) > reach + e.length:    # cheap reject: the edge cannot reach
            continue
        xv, yv = c * p[:, 0] + s * p[:, 1], -s * p[:, 0] + c * p[:, 1]     # map -> vehicle frame
        col = (spec.left - yv) / res - 0.5 + pad                             # cell centres at integers
        row = (spec.forward - xv) / res - 0.5 + pad
        lines.append(np.round(np.stack([col, row], 1) * 4).astype(np.int32))
    if lines:
        cv2.polylines(mask, lines, False, 0, thickness=1, lineType=cv2.LINE_8, shift=2)
    if (mask == 0).any():
        dist = cv2.distanceTransform(mask, cv2.DIST_L2, cv2.DIST_MASK_PRECISE) * res
    else:
        dist = np.full(mask.shape, clip_m, np.float32)
    return np.minimum(dist[pad:pad + h, pad:pad + w], clip_m).astype(np.float32)
