"""The known-answer drive for the global EKF's fault tests and experiment: a circle with outlier bursts.

A vehicle drives a circle (radius 30 m, 5 m/s) with wheel speed and yaw rate at 50 Hz and good
position fixes (0.3 m noise) at 10 Hz; ``BURSTS`` replace the fixes of a 5 s window by outliers.
Used by tests/faults/test_ekf_recovery.py and experiments/ekf_outlier_recovery.py.
"""

import numpy as np

from src.runtime.ekf import make_global_ekf

RADIUS, SPEED = 30.0, 5.0
RATE = SPEED / RADIUS
FIX_STD, FIX_VAR = 0.3, 0.25


def truth(t):
    a = RATE * t
    return np.array([RADIUS * np.sin(a), RADIUS * (1 - np.cos(a)), a])


def circle(bad_fix=None, until=36.0, seed=0, extra=None):
    """Drive the circle; ``bad_fix(t, true_xy, rng)`` replaces the fix where it returns a value.
    ``extra(f, t)`` runs after each step. Returns the filter and rows (t, error m, health)."""
    rng = np.random.default_rng(seed)
    f = make_global_ekf(x0=[0, 0, 0, SPEED, 0, RATE, 0, 0])
    rows = []
    for k in range(1, int(round(until / 0.02)) + 1):
        t = k * 0.02
        f.update_wheel_speed(t, SPEED + rng.normal(0, 0.05))
        f.update_imu(t, RATE + rng.normal(0, 0.01))
        if k % 5 == 0:
            p = truth(t)[:2]
            z = p + rng.normal(0, FIX_STD, 2)
            bad = bad_fix(t, p, rng) if bad_fix is not None else None
            f.update_pose_fix(t, *(z if bad is None else bad), var_xy=FIX_VAR)
        if extra is not None:
            extra(f, t)
        rows.append((t, float(np.hypot(*(f.pose[:2] - truth(t)[:2]))), f.health))
    return f, rows


BURSTS = {
    "fixed point 1e6": lambda t, p, rng: np.array([1e6, 1e6]),
    "consistent 50 m offset": lambda t, p, rng: p + [50.0, 0.0] + rng.normal(0, FIX_STD, 2),
    "consistent 8 m offset": lambda t, p, rng: p + [0.0, 8.0] + rng.normal(0, FIX_STD, 2),
    "uniform garbage 500 m": lambda t, p, rng: p + rng.uniform(-500, 500, 2),
    "NaN": lambda t, p, rng: np.array([np.nan, np.nan]),
    "1e200": lambda t, p, rng: np.array([1e200, -1e200]),
}
BURST_T0, BURST_S = 20.0, 5.0


def burst_drive(kind: str, t0: float = BURST_T0, seconds: float = BURST_S, until: float = 36.0, seed: int = 0):
    """``circle`` with the fixes in [t0, t0 + seconds) replaced by ``BURSTS[kind]``."""
    burst = BURSTS[kind]
    return circle(lambda t, p, rng: burst(t, p, rng) if t0 <= t < t0 + seconds else None, until=until, seed=seed)
