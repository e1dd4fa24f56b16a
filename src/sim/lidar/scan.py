"""Render one HDL-64 revolution of a scene: pose, hits, range noise, intensity, non-returns (thesis 3.3.2).

The vehicle stands in a lane at a random place along the road, pitched with the road grade and
yawed with its heading; rays are cast in the world and the returns expressed in the sensor frame
(x forward, y left, z up, REP-103). Intensity is reflectivity x incidence x the laser's gain, plus
its bias and noise. A ray returns nothing when it meets nothing within range, when it hits closer
than the minimum range, or (with a probability rising with range and falling with the returned
energy) from dark, grazing surfaces far away: that is what makes the non-return flag informative.
Non-returns are kept in the scan (organised 64 x 2048, zeros for x, y, z, intensity, flag 0) and
keep the class of what the ray would have hit (0 for sky).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from src.geometry.rotations import quat_from_rpy
from src.sim.lidar.raycast import cast
from src.sim.lidar.scene import UNLABELED, Scene
from src.sim.lidar.sensor import Lasers, SensorParams, ray_directions


@dataclass
class RenderedScan:
    xyz: np.ndarray        # (N, 3) float32, sensor frame; zeros where not returned
    intensity: np.ndarray  # (N,) float32 in [0, 1]
    ring: np.ndarray       # (N,) int16, 0 = top laser
    returned: np.ndarray   # (N,) bool
    semantic: np.ndarray   # (N,) uint16 SemanticKITTI class
    width: int
    height: int


def render_scan(scene: Scene, sensor: SensorParams, lasers: Lasers, rng: np.random.Generator,
                x0: float | None = None) -> RenderedScan:
    x0 = float(rng.uniform(-30, 30)) if x0 is None else x0
    lane = float(rng.choice([-1, 1]) * scene.width / 4 + rng.normal(0, 0.2))
    y0 = float(scene.centre(np.array(x0))) + lane
    yaw = scene.heading(x0) + rng.normal(0, 0.02) + (np.pi if lane > 0 else 0.0)
    pitch_slope = (scene.road_height(x0 + 1.0) - scene.road_height(x0 - 1.0)) / 2.0
    pitch = -np.arctan(pitch_slope) * (1 if lane <= 0 else -1)    # nose up on an up-slope (REP-103: +pitch = nose down)
    ground = float(scene.height(np.array(x0), np.array(y0)))
    origin = np.array([x0, y0, ground + sensor.mount_height_m])
    R = Rotation.from_quat(quat_from_rpy(rng.normal(0, 0.005), pitch + rng.normal(0, 0.005), yaw)).as_matrix()[0]

    d_sensor, ring = ray_directions(sensor, lasers)
    d_world = d_sensor @ R.T
    t, label, refl, cos_inc = cast(scene, origin, d_world, 0.5, sensor.max_range_m, rng)

    hit = np.isfinite(t)
    t_noisy = t + rng.normal(0.0, 1.0, len(t)) * lasers.range_noise[ring]
    energy = refl * (0.5 + 0.5 * cos_inc)
    scale = sensor.dropout_range_m * np.sqrt(np.maximum(energy, 1e-3) / 0.15)
    p_return = np.exp(-np.square(np.where(hit, t, 0.0) / scale))
    returned = hit & (t_noisy >= sensor.min_range_m) & (rng.random(len(t)) < p_return)

    intensity = energy * lasers.gain[ring] + lasers.bias[ring] + rng.normal(0, sensor.intensity_noise, len(t))
    intensity = np.where(returned, np.clip(intensity, 0.0, 1.0), 0.0).astype(np.float32)
    xyz = np.where(returned[:, None], d_sensor * np.where(returned, t_noisy, 0.0)[:, None], 0.0).astype(np.float32)
    label = np.where(hit, label, UNLABELED).astype(np.uint16)
    return RenderedScan(xyz, intensity, ring, returned, label, sensor.n_columns, sensor.n_lasers)
