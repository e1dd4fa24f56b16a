"""The BEV grid around the vehicle and the poses that map points into it (thesis 4.3.2, BEV Projection).

Grid convention (shared with the HD-map label rasterizer and the BEV dataset, src/data/bev):
vehicle frame REP-103 (x forward, y left, z up), the vehicle origin inside the grid (at its centre
by default), image row 0 = farthest forward (x max), column 0 = farthest left (y max). Cell
(r, c) of a grid at resolution ``res`` covers x in (forward - (r+1) res, forward - r res] and
y in (left - (c+1) res, left - c res]; the output grid is the finest resolution's.

``BevGridSpec`` holds the extent and the resolutions (finest first, each an integer multiple of
the finest, every extent a whole number of coarsest cells so the levels nest exactly), and
``grid_affine`` gives the 3x4 matrix that takes a point in any frame to (row + 1, col + 1, z) in
the current grid, the +1 being a one-cell border that collects everything outside the extent.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

_TOL = 1e-6


@dataclass(frozen=True)
class BevGridSpec:
    """Extent in metres from the vehicle origin and resolutions in metres (finest first)."""

    forward: float = 25.6    # thesis 4.3.2 does not print it; ours: a 51.2 m square = 256 cells at 0.2 m
    back: float = 25.6
    left: float = 25.6
    right: float = 25.6
    resolutions: tuple = (0.2, 0.4, 0.8)   # ours: 4.3.2 "several resolutions"; factors of 2 nest exactly

    def __post_init__(self) -> None:
        res = tuple(float(r) for r in np.atleast_1d(np.asarray(self.resolutions, dtype=float)))
        object.__setattr__(self, "resolutions", res)
        if not res or not all(np.isfinite(r) and r > 0 for r in res):
            raise ValueError(f"BevGridSpec.resolutions={self.resolutions!r}: expected positive metres, finest first")
        for name in ("forward", "back", "left", "right"):
            v = float(getattr(self, name))
            if not np.isfinite(v) or v < 0:
                raise ValueError(f"BevGridSpec.{name}={v}: expected a finite distance >= 0 in metres")
            object.__setattr__(self, name, v)
        if self.forward + self.back <= 0 or self.left + self.right <= 0:
            raise ValueError("BevGridSpec: the extent (forward + back, left + right) must be > 0 m in both axes")
        for r in res:
            f = r / res[0]
            if abs(f - round(f)) > _TOL or round(f) < 1:
                raise ValueError(f"BevGridSpec.resolutions={res}: each must be an integer multiple >= 1 of the "
                                 f"finest (first) one, got {r} / {res[0]}")
        for i in range(1, len(res)):
            a, b = round(res[i - 1] / res[0]), round(res[i] / res[0])
            if b % a:
                raise ValueError(f"BevGridSpec.resolutions={res}: each must be an integer multiple of the previous "
                                 f"one so the levels nest")
        for name in ("forward", "back", "left", "right"):
            v = getattr(self, name)
            for r in res:
                if abs(v / r - round(v / r)) > _TOL:
                    raise ValueError(f"BevGridSpec.{name}={v} m is not a whole number of {r} m cells; "
                                     f"every extent must be a multiple of every resolution")

        h, w = self.level_shape(0)
        if (h + 2) * (w + 2) >= 2 ** 24:
            raise ValueError(f"BevGridSpec: {h} x {w} cells at {res[0]} m; the aggregation keys cells in float32, "
                             f"so (H + 2) * (W + 2) must stay below 2**24 (about 4094 x 4094)")

    @classmethod
    def square(cls, side: float = 51.2, resolutions=(0.2, 0.4, 0.8)) -> "BevGridSpec":
        """A square of ``side`` metres centred on the vehicle."""
        return cls(side / 2, side / 2, side / 2, side / 2, tuple(resolutions))

    @property
    def resolution(self) -> float:
        """The output (finest) resolution in metres."""
        return self.resolutions[0]

    def level_shape(self, level: int) -> tuple[int, int]:
        r = self.resolutions[level]
        return int(round((self.forward + self.back) / r)), int(round((self.left + self.right) / r))

    @property
    def shape(self) -> tuple[int, int]:
        """(H, W) of the output grid."""
        return self.level_shape(0)

    def factors(self) -> tuple[int, ...]:
        """Each level's cell size in finest cells."""
        return tuple(int(round(r / self.resolutions[0])) for r in self.resolutions)


def cell_centers(spec: BevGridSpec) -> np.ndarray:
    """(H, W, 2) vehicle-frame (x, y) of the output grid's cell centres."""
    h, w = spec.shape
    r = spec.resolution
    x = spec.forward - (np.arange(h) + 0.5) * r
    y = spec.left - (np.arange(w) + 0.5) * r
    return np.stack(np.broadcast_arrays(x[:, None], y[None, :]), axis=-1).astype(np.float64)


def pose_matrix(pose, name: str = "pose") -> np.ndarray:
    """A 4x4 rigid transform from a (4, 4) matrix or an SE(2) pose (x, y, yaw) / (x, y, yaw, z)."""
    p = np.asarray(pose, dtype=np.float64)
    if p.shape == (4, 4):
        if not np.isfinite(p).all():
            raise ValueError(f"{name}: the 4x4 transform has non-finite entries")
        if not np.allclose(p[3], (0, 0, 0, 1), atol=1e-9):
            raise ValueError(f"{name}: the last row of a 4x4 transform must be (0, 0, 0, 1), got {p[3]}")
        rot = p[:3, :3]
        if not np.allclose(rot @ rot.T, np.eye(3), atol=1e-5) or np.linalg.det(rot) < 0:
            raise ValueError(f"{name}: the upper-left 3x3 block is not a rotation matrix")
        return p
    if p.shape in ((3,), (4,)):
        if not np.isfinite(p).all():
            raise ValueError(f"{name}: SE(2) pose {p} has non-finite entries")
        c, s = np.cos(p[2]), np.sin(p[2])
        m = np.eye(4)
        m[:2, :2] = ((c, -s), (s, c))
        m[:3, 3] = (p[0], p[1], p[3] if p.shape == (4,) else 0.0)
        return m
    raise ValueError(f"{name}: shape {p.shape}; expected a (4, 4) transform or an SE(2) pose (x, y, yaw[, z])")


def invert_pose(m: np.ndarray) -> np.ndarray:
    """Inverse of a 4x4 rigid transform."""
    out = np.eye(4)
    out[:3, :3] = m[:3, :3].T
    out[:3, 3] = -m[:3, :3].T @ m[:3, 3]
    return out


def grid_affine(spec: BevGridSpec, t_current_frame: np.ndarray) -> np.ndarray:
    """3x4 matrix: point p in a frame F -> (row + 1, col + 1, z) of the finest grid of the current
    vehicle frame, given the 4x4 transform F -> current. Rows/cols are fractional; their floor is the
    cell, and 0 or H + 1 / W + 1 the border outside the extent."""
    r = spec.resolution
    m = np.asarray(t_current_frame, dtype=np.float64)[:3, :].copy()
    m[0] *= -1.0 / r
    m[1] *= -1.0 / r
    m[0, 3] += spec.forward / r + 1.0
    m[1, 3] += spec.left / r + 1.0
    return m
