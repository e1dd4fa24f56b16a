"""An HDL-64-like spinning lidar: 64 lasers with their own elevation, intensity bias and noise (thesis 3.3.2).

The thesis's car carries a Velodyne HDL-64; its per-laser differences are why laser id is one of
the five SVM features (3.3.2). ``SensorParams`` holds the nominal sensor; ``draw_lasers`` draws one
unit's per-laser calibration errors (elevation offset, intensity gain/bias, range noise), fixed for
a dataset like a physical unit's. Ring 0 is the top laser, as in KITTI's point order.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SensorParams:
    n_lasers: int = 64                 # HDL-64E
    n_columns: int = 2048              # azimuth steps per revolution: 64 x 2048 = 131k rays (~130k points at 10 Hz)
    upper_elevation_deg: tuple[float, float] = (2.0, -8.33)     # HDL-64E upper block, 32 lasers (datasheet)
    lower_elevation_deg: tuple[float, float] = (-8.83, -24.33)  # HDL-64E lower block, 32 lasers (datasheet)
    mount_height_m: float = 1.73       # ours: KITTI's HDL-64 height above ground, so zero-shot z matches
    min_range_m: float = 2.5           # ours: returns closer than this (own roof/hood) are dropped as non-returns
    max_range_m: float = 120.0         # HDL-64E nominal range
    elevation_error_deg: float = 0.05  # ours: per-laser calibration error of the elevation angle
    gain_std: float = 0.15             # ours: per-laser intensity gain spread (the bias 3.3.2 mentions)
    bias_std: float = 0.04             # ours: per-laser intensity offset
    intensity_noise: float = 0.03      # ours: per-return intensity noise
    range_noise_m: tuple[float, float] = (0.01, 0.03)  # ours: per-laser range noise std (datasheet < 2 cm)
    dropout_range_m: float = 70.0      # ours: a dark surface at this range returns with probability ~1/e


@dataclass(frozen=True)
class Lasers:
    elevation: np.ndarray   # (64,) rad, ring 0 = top
    gain: np.ndarray        # (64,)
    bias: np.ndarray        # (64,)
    range_noise: np.ndarray  # (64,) m


def nominal_elevations(p: SensorParams) -> np.ndarray:
    half = p.n_lasers // 2
    upper = np.linspace(*p.upper_elevation_deg, half)
    lower = np.linspace(*p.lower_elevation_deg, p.n_lasers - half)
    return np.radians(np.concatenate([upper, lower]))


def draw_lasers(p: SensorParams, rng: np.random.Generator) -> Lasers:
    """One physical unit: nominal elevations plus fixed per-laser errors."""
    n = p.n_lasers
    return Lasers(
        elevation=nominal_elevations(p) + np.radians(rng.normal(0.0, p.elevation_error_deg, n)),
        gain=np.clip(rng.normal(1.0, p.gain_std, n), 0.5, 1.6),
        bias=rng.normal(0.0, p.bias_std, n),
        range_noise=rng.uniform(*p.range_noise_m, n),
    )


def ray_directions(p: SensorParams, lasers: Lasers) -> tuple[np.ndarray, np.ndarray]:
    """Unit ray directions in the sensor frame, ring-major (64 * n_columns, 3), and each ray's ring.

    Columns sweep azimuth from +pi downwards, the order of one Velodyne revolution.
    """
    azimuth = np.pi - (np.arange(p.n_columns) + 0.5) * (2 * np.pi / p.n_columns)
    el = lasers.elevation[:, None]
    d = np.stack(np.broadcast_arrays(np.cos(el) * np.cos(azimuth), np.cos(el) * np.sin(azimuth), np.sin(el)), -1)
    ring = np.repeat(np.arange(p.n_lasers, dtype=np.int16), p.n_columns)
    return d.reshape(-1, 3), ring
