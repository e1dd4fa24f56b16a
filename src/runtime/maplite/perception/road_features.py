"""The five road-segmentation features of thesis 3.3.2, one implementation for training and the car.

Per point: elevation ``z`` (sensor frame), local variance ``v_p = 1/|N_p| sum |p_i - mean|^2`` over
a window of the scan's range image (rings x azimuth columns, so it is O(n): per-cell sums, a box
filter, one lookup per point), intensity, laser id and the non-return flag. Non-returns get z,
variance and intensity 0 and flag 1. ``road_features`` returns the (N, 5) float32 matrix
[z, variance, intensity, non_return, laser_id] that the exported SVM takes (the model turns the
laser id into a per-laser term itself); ``expand_one_hot`` expands it for scikit-learn.
Numpy/scipy only.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import uniform_filter, uniform_filter1d

from src.data.lidar.range_image import azimuth_columns

FEATURE_NAMES = ("z", "local_variance", "intensity", "non_return", "laser_id")
N_DENSE = 4                # z, variance, intensity, non_return: standardised, one weight each
VARIANCE_EPS = 1e-4        # ours: the linear models see log(v + eps); below a flat surface's range-noise variance
DEFAULT_WINDOW = (1, 9)    # ours: rings x columns of N_p (thesis gives no size); along one ring the spread
                           # is the surface texture, across rings it is mostly the ring spacing


def local_variance(xyz: np.ndarray, ring: np.ndarray, returned: np.ndarray, n_lasers: int, n_columns: int,
                   window: tuple[int, int] = DEFAULT_WINDOW) -> np.ndarray:
    """Variance of the returned points in each point's range-image window (0 for non-returns)."""
    returned = np.asarray(returned, dtype=bool)
    if not returned.any():
        return np.zeros(len(xyz), dtype=np.float32)
    # every point gets a cell; non-returns count 0 and sit at the origin, so no fancy indexing is needed
    cell = np.asarray(ring, dtype=np.intp) * n_columns + azimuth_columns(xyz, n_columns)
    size = n_lasers * n_columns
    if not returned.all() and np.any(xyz[~returned]):
        xyz = np.where(returned[:, None], xyz, 0.0)  # non-returns must add nothing to the sums
    x, y, z = (xyz[:, k].astype(np.float64) for k in range(3))
    # float64 sums: E|p|^2 - |E p|^2 then loses < 1e-11 m^2 at 120 m range
    box = [_box(np.bincount(cell, weights=v, minlength=size).reshape(n_lasers, n_columns), window)
           for v in (returned.astype(np.float64), x, y, z, x * x + y * y + z * z)]
    count = np.maximum(box[0], 1e-12)
    var_grid = box[4] / count - (np.square(box[1]) + np.square(box[2]) + np.square(box[3])) / np.square(count)
    var = var_grid.ravel()[cell]
    return np.where(returned, np.maximum(var, 0.0), 0.0).astype(np.float32)


def _box(grid: np.ndarray, window: tuple[int, int]) -> np.ndarray:
    """Mean over a (rings, columns) window: rings clamp at the top/bottom laser, columns wrap around."""
    if window[0] == 1:
        return uniform_filter1d(grid, window[1], axis=1, mode="wrap")
    return uniform_filter(grid, size=window, mode=("nearest", "wrap"))


def road_features(xyz: np.ndarray, intensity: np.ndarray, ring: np.ndarray, returned: np.ndarray,
                  n_lasers: int = 64, n_columns: int = 2048, window: tuple[int, int] = DEFAULT_WINDOW) -> np.ndarray:
    """(N, 5) float32: [z, local variance, intensity, non_return, laser_id] (thesis 3.3.2)."""
    returned = np.asarray(returned, dtype=bool)
    f = np.empty((len(xyz), 5), dtype=np.float32)
    f[:, 0] = np.where(returned, xyz[:, 2], 0.0)
    f[:, 1] = local_variance(xyz, ring, returned, n_lasers, n_columns, window)
    f[:, 2] = np.where(returned, intensity, 0.0)
    f[:, 3] = ~returned
    f[:, 4] = ring
    return f


def expand_one_hot(features: np.ndarray, n_lasers: int = 64) -> np.ndarray:
    """(N, 5) -> (N, 4 + n_lasers) float32 [z, log(v + eps), intensity, non_return, one-hot laser]: the input
    of the scikit-learn / skl2onnx form of the linear SVM (one weight per laser = its bias term)."""
    out = np.zeros((len(features), N_DENSE + n_lasers), dtype=np.float32)
    out[:, :N_DENSE] = features[:, :N_DENSE]
    out[:, 1] = np.log(np.maximum(features[:, 1], 0.0) + VARIANCE_EPS)
    out[np.arange(len(features)), N_DENSE + np.clip(features[:, 4].astype(np.int64), 0, n_lasers - 1)] = 1.0
    return out
