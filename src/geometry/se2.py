"""Planar rigid transforms (x, y, theta) used by registration and the MapLite stack.

compose(a, b) = a (+) b: b expressed in a's frame, taken to a's parent frame;
inverse(a) such that compose(a, inverse(a)) = 0; between(a, b) = inverse(a) (+) b, the odometry
increment Z^o of thesis 3.3.3. Angles are wrapped with src.geometry.angles.
"""

from __future__ import annotations

import numpy as np

from src.geometry.angles import wrap_to_pi


def compose(a, b) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    return np.stack([a[..., 0] + c * b[..., 0] - s * b[..., 1],
                     a[..., 1] + s * b[..., 0] + c * b[..., 1],
                     wrap_to_pi(a[..., 2] + b[..., 2])], axis=-1)


def inverse(a) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    return np.stack([-c * a[..., 0] - s * a[..., 1], s * a[..., 0] - c * a[..., 1], wrap_to_pi(-a[..., 2])], axis=-1)


def between(a, b) -> np.ndarray:
    return compose(inverse(a), b)


def transform_points(pose, pts) -> np.ndarray:
    """Points (N, 2) in the frame of ``pose`` -> the parent frame."""
    pose = np.asarray(pose, dtype=float)
    c, s = np.cos(pose[2]), np.sin(pose[2])
    pts = np.asarray(pts, dtype=float)
    return np.stack([pose[0] + c * pts[:, 0] - s * pts[:, 1], pose[1] + s * pts[:, 0] + c * pts[:, 1]], axis=1)


def to_frame(pose, pts) -> np.ndarray:
    """Points (N, 2) in the parent frame -> the frame of ``pose``."""
    return transform_points(inverse(pose), pts)
