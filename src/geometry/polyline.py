"""Polylines in the plane: arc length, unit vectors, tangents and normals, points at an arc length.

The small pieces of geometry that the maps, the planners, the HD map model (thesis 4.3.1: knots
and ports are placed by arc length along the SD polylines) and the simulated worlds share. A
polyline is an (N, 2) array of points; its arc length ``s`` is the (N,) cumulative distance from
the first point, so ``s[0] = 0`` and ``s[-1]`` is the length.
"""

from __future__ import annotations

import numpy as np


def arc_length(points: np.ndarray) -> np.ndarray:
    """(N,) cumulative arc length along ``points`` (N, 2): 0 at the first point, the length at the last."""
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])


def unit(v: np.ndarray, eps: float = 1e-12) -> np.ndarray:
    """``v`` (..., 2) scaled to length 1 along its last axis; a vector not longer than ``eps`` is kept as it is."""
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(n > eps, n, 1.0)


def rot90(v: np.ndarray) -> np.ndarray:
    """``v`` (..., 2) turned 90 degrees counter-clockwise: the left normal of a direction."""
    return np.stack([-v[..., 1], v[..., 0]], axis=-1)


def point_at(points: np.ndarray, s_points: np.ndarray, s) -> np.ndarray:
    """Points (..., 2) at arc lengths ``s`` along ``points``, whose own arc lengths are ``s_points``
    (linear between vertices; np.interp holds the end points beyond the ends)."""
    return np.stack([np.interp(s, s_points, points[:, 0]), np.interp(s, s_points, points[:, 1])], axis=-1)


def project_on_segments(point: np.ndarray, a: np.ndarray, b: np.ndarray):
    """Nearest point of each segment a[i] -> b[i] (a, b (n, 2)) to ``point`` (2,).

    Returns (t, d, ab, L2): the fraction t in [0, 1] of the nearest point along each segment, its
    distance d to ``point``, the segment vectors ab = b - a and their squared lengths L2 (at least
    1e-12, so that a zero-length segment projects onto its start)."""
    ab = b - a
    L2 = np.maximum((ab ** 2).sum(1), 1e-12)
    t = np.clip(((point - a) * ab).sum(1) / L2, 0.0, 1.0)
    d = np.linalg.norm(a + t[:, None] * ab - point, axis=1)
    return t, d, ab, L2


def distance_to_polyline(point: np.ndarray, points: np.ndarray) -> float:
    """Distance from ``point`` to the polyline ``points``; inf for fewer than two points."""
    a, b = points[:-1], points[1:]
    return float(np.min(project_on_segments(point, a, b)[1])) if len(a) else np.inf


def chord_window(s, half, length):
    """Arc lengths (a, b) of the chord that gives the tangent at ``s``: [s - half, s + half] with
    half at most length / 2, clipped to [0, length], and never shorter than 1 mm (at an end, the
    1 mm before or after it), so that the chord always has a direction."""
    h = np.minimum(half, 0.5 * length)
    a = np.clip(s - h, 0.0, length)
    b = np.clip(s + h, 0.0, length)
    b = np.where(b - a < 1e-9, np.minimum(a + 1e-3, length), b)
    a = np.where(b - a < 1e-9, b - 1e-3, a)
    return a, b


class PolylineFrame:
    """Arc-length access to one polyline: points, unit tangents and left normals at any s.

    Repeated vertices are dropped. ``s`` is clipped to [0, length]. The tangent at s is the unit
    chord over ``chord_window(s, tangent_half_m, length)``: a window of a metre or so smooths the
    kinks of map vertices. ``p`` holds the kept vertices and ``cum`` their arc lengths.
    """

    def __init__(self, polyline: np.ndarray, tangent_half_m: float):
        p = np.asarray(polyline, float)
        seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
        keep = np.concatenate([[True], seg > 1e-9])
        self.p = p[keep]
        self.cum = arc_length(self.p)
        self.length = float(self.cum[-1])
        self.tangent_half_m = tangent_half_m

    def point(self, s) -> np.ndarray:
        s = np.clip(np.asarray(s, float), 0.0, self.length)
        return point_at(self.p, self.cum, s)

    def tangent(self, s) -> np.ndarray:
        a, b = chord_window(np.asarray(s, float), self.tangent_half_m, self.length)
        return unit(self.point(b) - self.point(a))

    def normal(self, s) -> np.ndarray:
        return rot90(self.tangent(s))
