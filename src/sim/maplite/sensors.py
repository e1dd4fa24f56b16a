"""Sensors of the MapLite world: wheel encoders, IMU, GPS at start, labelled lidar (thesis 3.3.2, 3.4.1).

- Encoders: speed with a per-run scale error and white noise; IMU: yaw rate with a per-run bias
  and white noise. Dead-reckoning with these drifts off a 6 m road within a few hundred metres
  (Fig. 3-4); ``dropout`` windows model odometry outages (messages not delivered).
- GPS: one fix at initialisation (3.4.1), metre-level error.
- Lidar: ground returns of a spinning scanner (``n_points`` per scan, range density falling with
  distance, out to ``max_range``), each labelled road/off-road from the true roads, then corrupted
  like the linear SVM of Table 3.1 (recall 0.84, precision 0.91): road points flip to off-road
  with probability 1 - recall, off-road points flip to road at the rate that gives that precision,
  and labels within ``edge_blur`` of the road edge are a coin flip. Points are in the vehicle frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from src.geometry.se2 import transform_points
from src.sim.maplite.world import TrueRoads


@dataclass
class SensorParams:
    encoder_scale_std: float = 0.01     # ours: per-run wheel-radius error (1 %)
    encoder_noise: float = 0.05         # ours: m/s
    gyro_bias_std: float = 0.003        # ours: rad/s per-run bias
    gyro_noise: float = 0.01            # ours: rad/s
    gps_error: float = 1.5              # ours: m (std per axis) of the one initial fix
    gps_heading_error: float = 0.02     # ours: rad
    n_points: int = 2500                # ours: ground returns used per scan
    min_range: float = 2.5              # ours
    max_range: float = 30.0             # ours: sensor range X of 3.3.5
    recall: float = 0.84                # Table 3.1 linear SVM
    precision: float = 0.91             # Table 3.1 linear SVM
    edge_blur: float = 0.4              # ours: m


class Odometer:
    def __init__(self, p: SensorParams, rng: np.random.Generator):
        self.p, self.rng = p, rng
        self.scale = 1.0 + rng.normal(0, p.encoder_scale_std)
        self.bias = rng.normal(0, p.gyro_bias_std)

    def wheel_speed(self, v: float) -> float:
        return self.scale * v + self.rng.normal(0, self.p.encoder_noise) * (v > 0.01)

    def yaw_rate(self, w: float) -> float:
        return w + self.bias + self.rng.normal(0, self.p.gyro_noise)


def gps_fix(pose, p: SensorParams, rng: np.random.Generator) -> np.ndarray:
    return np.asarray(pose, dtype=float) + np.array([*rng.normal(0, p.gps_error, 2), rng.normal(0, p.gps_heading_error)])


class Lidar:
    def __init__(self, roads: TrueRoads, p: SensorParams, rng: np.random.Generator):
        self.roads, self.p, self.rng = roads, p, rng

    def scan(self, pose) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(points in the vehicle frame (N, 2), SVM-like labels, true labels)."""
        p, rng = self.p, self.rng
        u = rng.uniform(0, 1, p.n_points)
        r = p.min_range + (p.max_range - p.min_range) * u     # per-area density ~ 1/r, as rings spread
        a = rng.uniform(-np.pi, np.pi, p.n_points)
        local = np.stack([r * np.cos(a), r * np.sin(a)], axis=1)
        world = transform_points(pose, local)
        d, hw = self.roads.query(world)
        truth = d <= hw
        road_share = max(truth.mean(), 1e-3)
        fp = min((1 - p.precision) / p.precision * p.recall * road_share / max(1 - road_share, 1e-3), 0.5)
        flip = np.where(truth, rng.uniform(size=len(truth)) > p.recall, rng.uniform(size=len(truth)) < fp)
        labels = truth ^ flip
        edge = np.abs(d - hw) < p.edge_blur
        labels[edge] = rng.uniform(size=int(edge.sum())) < 0.5
        return local, labels, truth
