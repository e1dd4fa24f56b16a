"""Driven paths through an HD map's intersections: the ground-truth traversals of thesis 4.4.1.

A traversal follows one intersection lane, chained back through its first predecessors for
``before_m`` and on through its first successors for ``after_m`` (the thesis's sequences start
ten seconds before the intersection and end five seconds after it). Used by the HD map
estimator's tests, benchmarks and the Lanelet2 export tests to drive through real maps.
"""

from __future__ import annotations

import numpy as np

from src.geometry.polyline import arc_length
from src.maps.hd_map import HDMap
from src.maps.sd_map import resample_polyline


def lane_path(hd: HDMap, lane_id: int, before_m: float = 50.0, after_m: float = 35.0, step_m: float = 1.0) -> np.ndarray:
    """(N, 2) centreline points every ``step_m`` through lane ``lane_id`` and its chained neighbours."""
    def chain(key: str, reach: float) -> list[int]:
        out, length, cur = [], 0.0, lane_id
        while length < reach and getattr(hd.lanes[cur], key):
            cur = getattr(hd.lanes[cur], key)[0]
            out.append(cur)
            length += hd.lanes[cur].length
        return out

    ids = chain("predecessors", before_m)[::-1] + [lane_id] + chain("successors", after_m)
    return resample_polyline(np.concatenate([hd.lanes[i].centerline() for i in ids]), step_m)


def poses_along(path: np.ndarray, step_m: float) -> list[np.ndarray]:
    """Poses (x, y, yaw) every ``step_m`` of arc length along ``path``, heading along it."""
    s = arc_length(path)
    poses = []
    for q in np.arange(0.0, s[-1], step_m):
        i = min(int(np.searchsorted(s, q)), len(path) - 2)
        d = path[i + 1] - path[i]
        poses.append(np.array([*path[i], np.arctan2(d[1], d[0])]))
    return poses


def intersection_traversal(hd: HDMap, intersection_id: int, before_m: float = 50.0, after_m: float = 35.0,
                           step_m: float = 4.0) -> tuple[list[np.ndarray], np.ndarray]:
    """Poses every ``step_m`` through the first lane of intersection ``intersection_id``, and the 1 m path."""
    path = lane_path(hd, hd.intersections[intersection_id].lane_ids[0], before_m, after_m)
    return poses_along(path, step_m), path
