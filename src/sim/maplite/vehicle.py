"""Kinematic bicycle vehicle with actuator lag (thesis 3.4: a Toyota Prius; 5.3.4 PID actuation).

State at the rear-axle centre (REP-103): x, y, theta, speed v, steering angle delta.
    x' = v cos theta,  y' = v sin theta,  theta' = v tan(delta) / L
The actuators take a steering-rate and an acceleration command; each reaches the vehicle through
a first-order lag (time constants ``steer_lag``, ``accel_lag``) and is clipped to its limits.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from src.geometry.angles import wrap_to_pi


@dataclass
class VehicleParams:
    wheelbase: float = 2.7          # Prius wheelbase (m)
    max_steer: float = 0.55         # rad at the road wheels (ours: Prius-like)
    max_steer_rate: float = 0.8     # rad/s (ours)
    steer_lag: float = 0.15         # s (ours)
    accel_lag: float = 0.3          # s (ours)
    max_accel: float = 2.0          # m/s^2 (ours)
    max_brake: float = 5.0          # m/s^2 (ours)


class Vehicle:
    def __init__(self, pose, params: VehicleParams | None = None, speed: float = 0.0):
        self.p = params or VehicleParams()
        self.x, self.y, self.theta = (float(v) for v in pose)
        self.v = speed
        self.delta = 0.0
        self.steer_rate = 0.0
        self.accel = 0.0
        self.yaw_rate = 0.0

    @property
    def pose(self) -> np.ndarray:
        return np.array([self.x, self.y, self.theta])

    def set_pose(self, pose, speed: float | None = None) -> None:
        self.x, self.y, self.theta = (float(v) for v in pose)
        if speed is not None:
            self.v = speed

    def step(self, steer_rate_cmd: float, accel_cmd: float, dt: float) -> None:
        p = self.p
        rate = float(np.clip(steer_rate_cmd, -p.max_steer_rate, p.max_steer_rate))
        acc = float(np.clip(accel_cmd, -p.max_brake, p.max_accel))
        self.steer_rate += (rate - self.steer_rate) * min(dt / p.steer_lag, 1.0)
        self.accel += (acc - self.accel) * min(dt / p.accel_lag, 1.0)
        self.delta = float(np.clip(self.delta + self.steer_rate * dt, -p.max_steer, p.max_steer))
        self.v = max(self.v + self.accel * dt, 0.0)
        self.yaw_rate = self.v * np.tan(self.delta) / p.wheelbase
        mid = self.theta + 0.5 * self.yaw_rate * dt
        self.x += self.v * np.cos(mid) * dt
        self.y += self.v * np.sin(mid) * dt
        self.theta = wrap_to_pi(self.theta + self.yaw_rate * dt)
