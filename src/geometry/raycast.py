"""Ray casting pieces shared by the simulated lidars: ray / box intersection, rays by azimuth sector.

The lidar world (thesis 3.3.2) and the BEV world (thesis 4.3.2, occlusion) cast many rays from
one origin against boxes turned about the vertical axis. ``ray_box`` is the slab method on a
batch of rays; ``azimuth_sector`` picks, from the rays sorted by azimuth once, those that can
reach an object seen under a given azimuth interval.
"""

from __future__ import annotations

import numpy as np


def ray_box(o: np.ndarray, d: np.ndarray, c: np.ndarray, half: np.ndarray, yaw: float):
    """Slab test of the rays ``o + t d`` (o (3,), d (n, 3)) against the box of centre ``c``, half
    sizes ``half`` (3,) and heading ``yaw`` (rad, about z).

    Returns (t, axis, sign, rot): the entry distance (inf where a ray misses the box or starts
    inside it), the box axis (0, 1, 2) of the face entered and the sign of its outward normal in
    box coordinates, and the world -> box rotation (a face normal n in box coordinates is
    ``n @ rot`` in the world). A ray parallel to a face on its plane (0 * inf) does not limit
    that slab.
    """
    cy, sy = np.cos(yaw), np.sin(yaw)
    rot = np.array([[cy, sy, 0.0], [-sy, cy, 0.0], [0.0, 0.0, 1.0]])   # world -> box
    ol = rot @ (o - c)
    dl = d @ rot.T
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / dl
        t1 = (-half - ol) * inv
        t2 = (half - ol) * inv
    tmin = np.minimum(t1, t2)
    tmin = np.where(np.isnan(tmin), -np.inf, tmin)
    tn = tmin.max(axis=1)
    tf = np.nanmin(np.maximum(t1, t2), axis=1)
    axis = tmin.argmax(axis=1)
    sign = -np.sign(dl[np.arange(len(dl)), axis])
    hit = (tn <= tf) & (tn > 0)
    return np.where(hit, tn, np.inf), axis, sign, rot


def azimuth_sector(az_sorted: np.ndarray, centre: float, half: float) -> np.ndarray:
    """Positions in ``az_sorted`` (ascending azimuths in [-pi, pi]) within ``half`` of ``centre``,
    wrapping at +-pi; every position when ``half`` >= pi."""
    if half >= np.pi:
        return np.arange(len(az_sorted))
    lo, hi = centre - half, centre + half
    parts = [np.arange(np.searchsorted(az_sorted, max(lo, -np.pi)), np.searchsorted(az_sorted, min(hi, np.pi)))]
    if lo < -np.pi:
        parts.append(np.arange(np.searchsorted(az_sorted, lo + 2 * np.pi), len(az_sorted)))
    if hi > np.pi:
        parts.append(np.arange(0, np.searchsorted(az_sorted, hi - 2 * np.pi)))
    return np.concatenate(parts)
