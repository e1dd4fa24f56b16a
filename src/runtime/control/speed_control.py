"""Speed set-points: the law of thesis 5.5.2 and the dynamic speed controller of 3.4.1.

5.5.2:  v = min(v_max, alpha v_max / |delta|)          (alpha = 0.1 in the thesis)

3.4.1: the dynamic controller forward-simulates pure pursuit along the path for a fixed distance,
reads the curvature kappa(s) the vehicle will drive, and solves analytically for the largest speed
that keeps, over that horizon,
  1) v <= v_max,
  2) acceleration <= a_accel          (v_cmd <= max(v_cmd_prev, v_now) + a_accel dt),
  3) deceleration <= a_decel          (v(0)^2 <= v_lim(s)^2 + 2 a_decel s for every s ahead),
  4) centripetal acceleration <= a_lat (v_lim(s) = sqrt(a_lat / |kappa(s)|)).
A stop at distance s_stop (goal, end of path) is the limit v_lim(s_stop) = 0.

Faults (ours): a non-finite measured speed or time step holds the last set-point's base, a
non-finite stop distance is a stop here, and a non-finite path or set-point gives 0 (stop).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from src.runtime.control.pure_pursuit import PurePursuit


def speed_law(delta: float, v_max: float, alpha: float = 0.1) -> float:
    """Eq. of 5.5.2."""
    return float(v_max) if abs(delta) < 1e-9 else float(min(v_max, alpha * v_max / abs(delta)))


def simulate_pure_pursuit(path: np.ndarray, controller: PurePursuit, distance: float, step: float = 1.0,
                          max_steer: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Drive a kinematic bicycle with pure pursuit along ``path`` (vehicle frame) for ``distance``.

    Returns arc lengths s and curvatures kappa = tan(delta) / L of the predicted trajectory.
    """
    pose = np.zeros(3)
    n = max(int(distance / step), 1)
    s_out, k_out = np.zeros(n), np.zeros(n)
    max_steer = controller.max_steer if max_steer is None else max_steer
    for i in range(n):
        c, s = np.cos(pose[2]), np.sin(pose[2])
        local = (path - pose[:2]) @ np.array([[c, -s], [s, c]])
        delta = controller.command(local)
        delta = 0.0 if delta is None else float(np.clip(delta, -max_steer, max_steer))
        kappa = np.tan(delta) / controller.L
        s_out[i], k_out[i] = i * step, kappa
        pose = pose + np.array([step * np.cos(pose[2] + 0.5 * kappa * step),
                                step * np.sin(pose[2] + 0.5 * kappa * step), kappa * step])
    return s_out, k_out


@dataclass
class SpeedLimits:
    v_max: float = 8.0         # 5.5.2: v_max = 10-20 mph (4.5-8.9 m/s)
    a_accel: float = 1.0       # 3.4.1 limit 2 (ours: value not given)
    a_decel: float = 2.0       # 3.4.1 limit 3 (ours)
    a_lat: float = 1.5         # 3.4.1 limit 4 (ours)
    horizon: float = 40.0      # 3.4.1 "a fixed distance" (ours)
    step: float = 1.0          # ours: forward-simulation step (m)


class DynamicSpeedController:
    def __init__(self, limits: SpeedLimits, pursuit: PurePursuit):
        self.lim = limits
        self.pursuit = pursuit
        self.last = 0.0            # last set-point: limit 2 ramps the set-point, not the measurement

    def limit_profile(self, s: np.ndarray, kappa: np.ndarray, s_stop: float | None = None) -> np.ndarray:
        v = np.minimum(self.lim.v_max, np.sqrt(self.lim.a_lat / np.maximum(np.abs(kappa), 1e-9)))
        if s_stop is not None:
            v = np.where(s >= s_stop, 0.0, v)
        return v

    def max_speed(self, s: np.ndarray, v_lim: np.ndarray) -> float:
        """Largest v(0) with v(0)^2 <= v_lim(s)^2 + 2 a_decel s for all s (limit 3)."""
        return float(np.min(np.sqrt(v_lim ** 2 + 2.0 * self.lim.a_decel * s)))

    def command(self, path_vehicle: np.ndarray, v_now: float, dt: float, s_stop: float | None = None) -> float:
        """Speed set-point; 0 when there is no path."""
        if path_vehicle is None or len(path_vehicle) < 2 or not np.all(np.isfinite(path_vehicle)):
            self.last = 0.0
            return 0.0
        if not np.isfinite(v_now):
            v_now = self.last
        if not (np.isfinite(dt) and dt > 0):
            dt = 0.0
        if s_stop is not None and not np.isfinite(s_stop):
            s_stop = 0.0
        s, kappa = simulate_pure_pursuit(path_vehicle, self.pursuit, self.lim.horizon, self.lim.step)
        v = self.max_speed(s, self.limit_profile(s, kappa, s_stop))
        if s_stop is not None:
            v = min(v, float(np.sqrt(2.0 * self.lim.a_decel * max(s_stop, 0.0))))
        base = max(self.last, min(v_now, self.lim.v_max))
        self.last = float(max(min(v, base + self.lim.a_accel * dt), 0.0))
        if not np.isfinite(self.last):
            self.last = 0.0
        return self.last
