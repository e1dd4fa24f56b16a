"""Shared synthetic scenes for the LGPR correlation localizer tests (simulated world, thesis 5.4)."""

import numpy as np

from src.sim.lgpr.properties import WorldProbe

X0, Y0 = 457100.0, 5430100.0
SPACING = 0.1  # m between map sweeps (12.6 m/s at 126 Hz)


def curved_path(length_m=40.0, radius=60.0, step=SPACING):
    s = np.arange(0.0, length_m, step)
    ang = s / radius
    x, y, yaw = X0 + radius * np.sin(ang), Y0 + radius * (1 - np.cos(ang)), ang
    roll, pitch = 0.005 * np.sin(s / 3.0), 0.004 * np.cos(s / 5.0)
    return s, x, y, yaw, roll, pitch


def offset(x, y, yaw, along=0.0, lateral=0.0):
    c, s = np.cos(yaw), np.sin(yaw)
    return x + c * along - s * lateral, y + s * along + c * lateral


class FakeRun:
    """The part of a PackedRun that localize_run reads: frames('gmr') and a poses table."""

    def __init__(self, frames, poses: dict):
        self._frames = frames
        self.poses = poses

    def frames(self, kind="gmr"):
        return self._frames


_PROBE = None


def probe() -> WorldProbe:
    global _PROBE
    if _PROBE is None:
        _PROBE = WorldProbe(seed=0)
    return _PROBE
