"""The four lidars of the BEV world (thesis 4.4.1: "four lidar sensors and six cameras").

Four upright 32-beam spinning units sit at the roof corners, each blocked by the car's own body on
its inboard side; together they see all around the car with only a small blind patch under it
(ours: the thesis does not describe the mounting). One ``scan`` is one revolution of all four, returned in the vehicle frame: range
noise, intensity = surface reflectivity x incidence falloff x unit gain + noise, random dropouts
and dark far surfaces that do not return.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from src.geometry.raycast import ray_box as _slab
from src.sim.bev.raycast import cast
from src.sim.bev.scene import Region, Scene


@dataclass(frozen=True)
class LidarParams:
    beams: int = 32                              # ours: VLP-32-class units
    elevation_deg: tuple[float, float] = (-25.0, 15.0)   # ours: VLP-32C field of view
    columns: int = 600                           # ours: 0.6 deg azimuth steps (CPU-sized)
    mounts: tuple = ((1.2, 0.75, 1.85), (1.2, -0.75, 1.85), (-1.6, 0.75, 1.85), (-1.6, -0.75, 1.85))  # ours: roof corners (x, y, z) m
    body_half: tuple[float, float, float] = (2.35, 0.93, 0.78)  # ours: 4.7 x 1.86 x 1.56 m car body
    body_center: tuple[float, float, float] = (-0.2, 0.0, 0.78)
    min_range_m: float = 1.0                     # ours
    max_range_m: float = 70.0                    # ours: ~60-80 m
    range_noise_m: float = 0.02                  # ours: VLP-32C +-3 cm
    intensity_noise: float = 0.02                # ours
    gain_std: float = 0.05                       # ours: per-unit intensity calibration spread
    dropout: float = 0.02                        # ours: random non-returns
    dark_dropout_range_m: float = 55.0           # ours: dark surfaces beyond this may not return


def beam_directions(p: LidarParams) -> np.ndarray:
    """(beams * columns, 3) unit directions in the unit's frame (= vehicle axes)."""
    el = np.radians(np.linspace(p.elevation_deg[1], p.elevation_deg[0], p.beams))
    az = np.linspace(-np.pi, np.pi, p.columns, endpoint=False)
    E, A = np.meshgrid(el, az, indexing="ij")
    return np.stack([np.cos(E) * np.cos(A), np.cos(E) * np.sin(A), np.sin(E)], axis=-1).reshape(-1, 3)


@dataclass
class Scan:
    points: np.ndarray      # (n, 3) vehicle frame at scan time
    intensity: np.ndarray   # (n,) in [0, 1]
    obstacle: np.ndarray    # (n,) index of the obstacle hit, -1 = ground


class LidarRig:
    def __init__(self, params: LidarParams = LidarParams(), seed: int = 0):
        self.p = params
        self.dirs = beam_directions(params)
        rng = np.random.default_rng([seed, 11])
        self.gain = 1.0 + rng.normal(0, params.gain_std, len(params.mounts))
        # per unit: rays that leave the unit through the car's own body never return
        body_c, body_h = np.array(params.body_center), np.array(params.body_half)
        self.free = []
        for m in params.mounts:
            tb = _slab(np.array(m, float), self.dirs, body_c, body_h, 0.0)[0]
            self.free.append(~np.isfinite(tb))

    def scan(self, scene: Scene, region: Region, T_world_vehicle: np.ndarray, rng: np.random.Generator) -> Scan:
        p = self.p
        R, tr = T_world_vehicle[:3, :3], T_world_vehicle[:3, 3]
        pts, inten, obs = [], [], []
        for u, mount in enumerate(p.mounts):
            dv = self.dirs[self.free[u]]
            o = R @ np.array(mount, float) + tr
            dw = dv @ R.T
            t, which, normal = cast(region, scene.obstacles, o, dw, p.min_range_m, p.max_range_m, rng)
            hit = np.isfinite(t)
            t, which, normal, dv, dw = t[hit], which[hit], normal[hit], dv[hit], dw[hit]
            xyz = o + t[:, None] * dw
            refl = np.empty(len(t))
            g = which < 0
            refl[g] = region.reflectivity_at(xyz[g, 0], xyz[g, 1])
            refl[~g] = np.clip(scene.obstacles.reflectivity[which[~g]] * (1 + rng.normal(0, 0.1, int((~g).sum()))),
                               0.02, 1.0)
            cos_inc = np.abs(np.sum(dw * normal, axis=1))
            keep = rng.random(len(t)) >= p.dropout
            keep &= ~((t > p.dark_dropout_range_m) & (rng.random(len(t)) > refl / 0.15))
            t = t + rng.normal(0, p.range_noise_m, len(t))
            local = np.array(mount, float) + t[:, None] * dv
            i = refl * (0.35 + 0.65 * np.sqrt(cos_inc)) * self.gain[u] + rng.normal(0, p.intensity_noise, len(t))
            pts.append(local[keep])
            inten.append(np.clip(i[keep], 0.0, 1.0))
            obs.append(which[keep])
        return Scan(np.concatenate(pts), np.concatenate(inten), np.concatenate(obs))
