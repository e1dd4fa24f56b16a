"""The SDT input channel of the BEV world's frames (thesis 4.3.2, 4.4.2): the car-side function.

The world renders each frame's SDT channel with the runtime's own ``sd_distance_channel``
(src/runtime/maplite2/bev/sdt.py), so the segmenter trains on exactly the channel the car computes.
"""

from __future__ import annotations

import numpy as np

from src.maps.sd_map import SDMap
from src.runtime.maplite2.bev.grid import BevGridSpec
from src.runtime.maplite2.bev.sdt import sd_distance_channel


def sd_distance(sd: SDMap, x: float, y: float, yaw: float, spec: BevGridSpec, clip_m: float) -> np.ndarray:
    """(H, W) float32 distance (m) from each finest cell centre to the SD centrelines, clipped at ``clip_m``."""
    return sd_distance_channel(sd, (x, y, yaw), spec, clip_m)
