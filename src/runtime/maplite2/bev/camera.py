"""Camera models and point painting: each lidar point gets the RGB of the pixel it projects to (thesis 4.3.2).

"Each point is then painted with RGB values by projecting the point into the image frame."
``CameraModel`` is a pinhole camera (K, optional OpenCV plumb-bob distortion k1, k2, p1, p2[, k3])
with its camera-to-vehicle extrinsic (camera frame: z forward, x right, y down). ``paint_points``
projects vehicle-frame points into each camera, keeps those in front of it (z > 0) whose
nearest pixel lies inside the image, and takes that pixel's colour. Where several cameras see a
point the most central view wins (smallest normalised radius from the principal axis, where lens
distortion and vignetting are least); ties go to the earlier camera. Parallax occlusion (a point
hidden from the camera by something nearer) is not modelled; the thesis does not either. Images are RGB
uint8, (height, width, 3); convert OpenCV's BGR first.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from src.runtime.maplite2.bev.grid import invert_pose, pose_matrix

MIN_DEPTH_M = 1e-3   # ours: "z > 0" with a margin against division blow-up


@dataclass
class CameraModel:
    K: np.ndarray                      # (3, 3) intrinsics
    T_vehicle_camera: np.ndarray       # (4, 4) camera -> vehicle
    width: int
    height: int
    distortion: np.ndarray | None = None   # (4,) or (5,) k1, k2, p1, p2[, k3]; None = none
    name: str = "camera"

    def __post_init__(self) -> None:
        where = f"CameraModel {self.name!r}"
        k = np.asarray(self.K, dtype=np.float64)
        if k.shape != (3, 3):
            raise ValueError(f"{where}: camera calibration of the wrong shape: K has shape {k.shape}, expected (3, 3)")
        if not np.isfinite(k).all() or k[0, 0] <= 0 or k[1, 1] <= 0 or not np.allclose(k[2], (0, 0, 1)):
            raise ValueError(f"{where}: K must be finite with fx, fy > 0 and last row (0, 0, 1), got {k.tolist()}")
        t = np.asarray(self.T_vehicle_camera, dtype=np.float64)
        if t.shape != (4, 4):
            raise ValueError(f"{where}: camera calibration of the wrong shape: T_vehicle_camera has shape "
                             f"{t.shape}, expected (4, 4) camera-to-vehicle")
        self.T_vehicle_camera = pose_matrix(t, f"{where}: T_vehicle_camera")
        self.K = k
        for name in ("width", "height"):
            v = getattr(self, name)
            if int(v) != v or int(v) <= 0:
                raise ValueError(f"{where}: {name}={v!r}, expected a positive integer number of pixels")
            setattr(self, name, int(v))
        if self.distortion is not None:
            d = np.asarray(self.distortion, dtype=np.float64).reshape(-1)
            if d.shape not in ((4,), (5,)) or not np.isfinite(d).all():
                raise ValueError(f"{where}: distortion has shape {d.shape}, expected (4,) or (5,) finite "
                                 f"k1, k2, p1, p2[, k3]")
            self.distortion = np.pad(d, (0, 5 - len(d)))
        self._T_camera_vehicle = invert_pose(self.T_vehicle_camera)

    def project_visible(self, points_vehicle: np.ndarray):
        """(N, 3) vehicle-frame points -> indices of the points whose nearest pixel is in the image and
        in front of the camera, their pixel (u, v) float64 (m, 2) and squared normalised radius (m,)
        (distance from the principal axis, used to rank cameras). Only points in front are projected."""
        rot, tr = self._T_camera_vehicle[:3, :3], self._T_camera_vehicle[:3, 3]
        z = points_vehicle @ rot[2] + tr[2]
        idx = np.flatnonzero(z > MIN_DEPTH_M)
        p = points_vehicle[idx] @ rot[:2].T + tr[:2]
        z = z[idx]
        x, y = p[:, 0] / z, p[:, 1] / z
        r2 = x * x + y * y
        if self.distortion is not None:
            k1, k2, p1, p2, k3 = self.distortion
            radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
            x, y = (x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x),
                    y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y)
        k = self.K
        u = k[0, 0] * x + k[0, 1] * y + k[0, 2]
        v = k[1, 1] * y + k[1, 2]
        # nearest pixel, OpenCV convention: pixel centres at integer coordinates
        inside = (u > -0.5) & (u < self.width - 0.5) & (v > -0.5) & (v < self.height - 0.5)
        return idx[inside], np.stack([u[inside], v[inside]], axis=1), r2[inside]

    def project(self, points_vehicle: np.ndarray):
        """(N, 3) vehicle-frame points -> pixel (u, v) (N, 2) (NaN where not visible), visible (N,) bool
        and squared normalised radius (N,) (NaN where not visible)."""
        pts = np.asarray(points_vehicle, dtype=np.float64)
        idx, uv, r2 = self.project_visible(pts)
        full_uv = np.full((len(pts), 2), np.nan)
        full_r2 = np.full(len(pts), np.nan)
        visible = np.zeros(len(pts), dtype=bool)
        full_uv[idx], full_r2[idx], visible[idx] = uv, r2, True
        return full_uv, visible, full_r2


@dataclass
class PaintedCloud:
    """One scan painted once on arrival: points (N, 3) vehicle frame, intensity (N,), rgb (N, 3)
    float32 in 0..255 with NaN where no camera sees the point."""

    points: np.ndarray
    intensity: np.ndarray
    rgb: np.ndarray = field(default=None)

    @property
    def seen(self) -> np.ndarray:
        return np.isfinite(self.rgb[:, 0])


def _check_images(images) -> list:
    out = []
    for i, item in enumerate(images):
        if not isinstance(item, (tuple, list)) or len(item) != 2 or not isinstance(item[1], CameraModel):
            raise ValueError(f"images[{i}]: expected a pair (image HxWx3 uint8, CameraModel)")
        img, cam = np.asarray(item[0]), item[1]
        if img.shape != (cam.height, cam.width, 3):
            raise ValueError(f"images[{i}] ({cam.name}): image has shape {img.shape}, expected "
                             f"({cam.height}, {cam.width}, 3) RGB to match its CameraModel")
        out.append((img, cam))
    return out


def paint_points(points_vehicle, images) -> np.ndarray:
    """(N, 3) vehicle-frame points, list of (RGB image, CameraModel) -> (N, 3) float32 RGB, NaN unseen."""
    pts = np.asarray(points_vehicle, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"paint_points: points_vehicle has shape {pts.shape}, expected (N, 3)")
    images = _check_images(images or [])
    rgb = np.full((len(pts), 3), np.nan, dtype=np.float32)
    best = np.full(len(pts), np.inf)
    finite = np.isfinite(pts).all(axis=1)
    pts = np.where(finite[:, None], pts, 0.0)
    for img, cam in images:
        idx, uv, r2 = cam.project_visible(pts)
        better = finite[idx] & (r2 < best[idx])
        idx, uv, r2 = idx[better], uv[better], r2[better]
        if len(idx) == 0:
            continue
        col = np.floor(uv[:, 0] + 0.5).astype(np.intp)
        row = np.floor(uv[:, 1] + 0.5).astype(np.intp)
        rgb[idx] = img[row, col, :3]
        best[idx] = r2
    return rgb
