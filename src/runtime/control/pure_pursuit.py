"""Pure pursuit path tracking (thesis 5.5.1; lookahead d = 8 m in 3.4.1).

The lookahead point is where the path, walked forward from the point nearest the vehicle, first
reaches distance d from the rear axle. With x the lateral offset of that point in the vehicle
frame (REP-103: y left) and L the wheelbase,

    delta = atan(2 x L / d^2)                                              (5.5.1)

(the arc through the rear axle and the lookahead point has curvature 2 x / d^2). Paths are in the
vehicle frame. An empty or degenerate path returns None (the caller stops: nothing to follow).

Speed-scheduled lookahead (ours): d(v) = clip(t_d v, d_min, d) with d = 8 m of 3.4.1 the value at
speed. A fixed 8 m lookahead cuts a sharp junction corner by about d (1 - cos(phi / 2)) where the
turn is phi: on a 90-110 degree turn at 5-7 m roads that is metres off the inner edge. At the
turn speeds of a junction (3-4 m/s) the car is stable with half of it, and cuts half as much.
With t_d = 0 the lookahead is the fixed d.
"""

from __future__ import annotations

import numpy as np


def lookahead_point(path: np.ndarray, d: float) -> np.ndarray | None:
    """Lookahead point on ``path`` (vehicle frame, vehicle at the origin) at distance d."""
    if path is None or len(path) < 2:
        return None
    r = np.linalg.norm(path, axis=1)
    i0 = int(np.argmin(r))
    for i in range(i0, len(path) - 1):
        a, b = path[i], path[i + 1]
        if np.linalg.norm(b) >= d:
            # solve |a + t (b - a)| = d for t in [0, 1]
            ab = b - a
            A, B, C = ab @ ab, 2 * a @ ab, a @ a - d * d
            disc = max(B * B - 4 * A * C, 0.0)
            t = (-B + np.sqrt(disc)) / (2 * A) if A > 0 else 1.0
            return a + np.clip(t, 0.0, 1.0) * ab
    return path[-1].copy()        # path ends within d: aim at its end


def steering_angle(lateral_offset: float, wheelbase: float, d: float) -> float:
    """Eq. 5.5.1: delta = atan(2 x L / d^2)."""
    return float(np.arctan2(2.0 * lateral_offset * wheelbase, d * d))


def scheduled_lookahead(v: float, d_max: float, d_min: float, t_d: float) -> float:
    """d(v) = clip(t_d v, d_min, d_max); d_max when t_d <= 0."""
    if t_d <= 0:
        return float(d_max)
    return float(np.clip(t_d * max(v, 0.0), min(d_min, d_max), d_max))


class PurePursuit:
    def __init__(self, wheelbase: float = 2.7, lookahead: float = 8.0, max_steer: float = 0.6,
                 min_lookahead: float = 8.0, lookahead_time: float = 0.0):
        self.L = wheelbase
        self.d = lookahead
        self.d_max, self.d_min, self.t_d = lookahead, min_lookahead, lookahead_time
        self.max_steer = max_steer

    def set_speed(self, v: float) -> float:
        """Schedule the lookahead for speed v (used by ``command`` and the speed controller's forward
        simulation); returns it."""
        self.d = scheduled_lookahead(v, self.d_max, self.d_min, self.t_d)
        return self.d

    def command(self, path_vehicle: np.ndarray) -> float | None:
        """Steering angle for a path in the vehicle frame; None if there is no usable path."""
        target = lookahead_point(path_vehicle, self.d)
        if target is None or not np.all(np.isfinite(target)):
            return None
        d = max(float(np.linalg.norm(target)), 1e-3)
        # behind the vehicle: steer fully towards its side rather than driving away from it
        if target[0] < 0:
            return float(np.sign(target[1]) * self.max_steer) if abs(target[1]) > 1e-6 else 0.0
        return float(np.clip(steering_angle(target[1], self.L, d), -self.max_steer, self.max_steer))
