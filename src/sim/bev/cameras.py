"""The six cameras of the BEV world (thesis 4.4.1: six cameras giving a 360-degree view).

Pinhole cameras (OpenCV frame: x right, y down, z forward) around the car, pitched slightly down;
each pixel's ray is cast into the same scene as the lidars, so colour painted onto lidar points
through ``src.runtime.maplite2.bev.projection`` shows the real parallax and occlusion effects (a lidar point
hidden from a camera by a parked car gets the car's colour). Shading: ambient + sun (Lambert) on
the hit surface's normal, per-camera exposure, pixel noise; misses are sky.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from src.geometry.raycast import ray_box as _slab
from src.sim.bev.raycast import cast
from src.sim.bev.scene import Region, Scene


@dataclass(frozen=True)
class CameraParams:
    width: int = 160                  # ours: small images keep the CPU cost low (thesis 1936 x 1216)
    height: int = 120
    hfov_deg: float = 80.0            # ours: six 80-degree cameras overlap by ~20 degrees
    pitch_deg: float = 12.0           # ours: looking slightly down at the road
    # ours: (x, y, z, yaw deg) on the car body: front, front-left, front-right, rear-left, rear-right, rear
    mounts: tuple = ((2.2, 0.0, 1.45, 0.0), (1.2, 0.95, 1.45, 55.0), (1.2, -0.95, 1.45, -55.0),
                     (-1.6, 0.95, 1.45, 125.0), (-1.6, -0.95, 1.45, -125.0), (-2.6, 0.0, 1.40, 180.0))
    max_range_m: float = 80.0         # ours: the ground is rendered only ~45 m around a drive
    noise: float = 0.015              # ours: pixel noise std (fraction of full scale)
    exposure_std: float = 0.05        # ours: per-camera gain spread
    body_half: tuple[float, float, float] = (2.35, 0.93, 0.78)   # the car body the lidars see (lidar.py)
    body_center: tuple[float, float, float] = (-0.2, 0.0, 0.78)


@dataclass(frozen=True)
class Camera:
    K: np.ndarray                 # (3, 3)
    T_vehicle_camera: np.ndarray  # (4, 4) camera -> vehicle
    width: int
    height: int


def make_cameras(p: CameraParams = CameraParams()) -> list[Camera]:
    f = 0.5 * p.width / np.tan(np.radians(p.hfov_deg) / 2)
    K = np.array([[f, 0, p.width / 2], [0, f, p.height / 2], [0, 0, 1.0]])
    cams = []
    th = np.radians(p.pitch_deg)
    for x, y, z, yaw_deg in p.mounts:
        psi = np.radians(yaw_deg)
        fwd = np.array([np.cos(th) * np.cos(psi), np.cos(th) * np.sin(psi), -np.sin(th)])
        right = np.array([np.sin(psi), -np.cos(psi), 0.0])
        down = np.cross(fwd, right)
        T = np.eye(4)
        T[:3, :3] = np.stack([right, down, fwd], axis=1)
        T[:3, 3] = (x, y, z)
        cams.append(Camera(K, T, p.width, p.height))
    return cams


def pixel_rays(cam: Camera) -> np.ndarray:
    """(H * W, 3) unit ray directions in the vehicle frame, row-major."""
    u, v = np.meshgrid(np.arange(cam.width) + 0.5, np.arange(cam.height) + 0.5)
    d = np.stack([(u - cam.K[0, 2]) / cam.K[0, 0], (v - cam.K[1, 2]) / cam.K[1, 1], np.ones_like(u)], -1)
    d = d.reshape(-1, 3) @ cam.T_vehicle_camera[:3, :3].T
    return d / np.linalg.norm(d, axis=1, keepdims=True)


class CameraRig:
    def __init__(self, params: CameraParams = CameraParams(), seed: int = 0):
        self.p = params
        self.cameras = make_cameras(params)
        self.rays = [pixel_rays(c) for c in self.cameras]
        rng = np.random.default_rng([seed, 12])
        self.exposure = 1.0 + rng.normal(0, params.exposure_std, len(self.cameras))
        body_c, body_h = np.array(params.body_center), np.array(params.body_half)
        self.body = [np.isfinite(_slab(c.T_vehicle_camera[:3, 3], r, body_c, body_h, 0.0)[0])
                     for c, r in zip(self.cameras, self.rays)]

    def render(self, scene: Scene, region: Region, T_world_vehicle: np.ndarray, sun: np.ndarray,
               rng: np.random.Generator) -> list[tuple[np.ndarray, Camera]]:
        """One image per camera: (H, W, 3) float32 RGB in [0, 1], with its camera."""
        R, tr = T_world_vehicle[:3, :3], T_world_vehicle[:3, 3]
        out = []
        for k, (cam, dv) in enumerate(zip(self.cameras, self.rays)):
            o = R @ cam.T_vehicle_camera[:3, 3] + tr
            dw = dv @ R.T
            rgb = np.empty((len(dv), 3))
            # sky: brighter toward the horizon
            elev = np.clip(dw[:, 2], 0, 1)[:, None]
            rgb[:] = np.array([0.75, 0.82, 0.92]) * (1 - elev) + np.array([0.35, 0.55, 0.85]) * elev
            t, which, normal = cast(region, scene.obstacles, o, dw, 0.3, self.p.max_range_m, rng)
            hit = np.isfinite(t)
            xyz = o + t[hit, None] * dw[hit]
            albedo = np.empty((int(hit.sum()), 3))
            g = which[hit] < 0
            albedo[g] = region.colour_at(xyz[g, 0], xyz[g, 1])
            albedo[~g] = scene.obstacles.albedo[which[hit][~g]]
            shade = 0.55 + 0.45 * np.clip(normal[hit] @ sun, 0, 1)
            rgb[hit] = albedo * shade[:, None]
            rgb[self.body[k]] = (0.12, 0.12, 0.13)     # the ego car's own body
            img = rgb * self.exposure[k] + rng.normal(0, self.p.noise, rgb.shape)
            out.append((np.clip(img, 0, 1).reshape(cam.height, cam.width, 3).astype(np.float32), cam))
        return out
