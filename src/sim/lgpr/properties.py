"""Measuring the world's properties the way the localizer sees them (thesis Eq. 5.1).

Used by the tests and the benchmark to check that the synthetic world has the correlation
structure the thesis's methods rely on: high correlation at the same pose across days, low
correlation a few tens of centimetres away, none between distant places, and the rain stretch.
"""

from __future__ import annotations

import numpy as np


def frame_correlation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Normalised correlation of Eq. 5.1, sum(A B) / sqrt(sum A^2 sum B^2), over the last two axes.

    ``a`` and ``b`` are (..., C, D) frames (e.g. .gmr, already mean-removed); broadcasting applies.
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    num = (a * b).sum(axis=(-2, -1))
    den = np.sqrt((a * a).sum(axis=(-2, -1)) * (b * b).sum(axis=(-2, -1)))
    return num / np.maximum(den, 1e-12)


def undo_stretch(frames: np.ndarray, stretch: float) -> np.ndarray:
    """Resample frames (..., D) recorded with time-depth stretch s back to the clear-weather axis.

    A feature at bin i in clear weather appears at bin s * i; the output at bin i takes the input
    at s * i by linear interpolation (beyond the window: 0).
    """
    f = np.asarray(frames, dtype=np.float64)
    n = f.shape[-1]
    src = np.arange(n) * float(stretch)
    i0 = np.floor(src).astype(int)
    w = src - i0
    valid = i0 < n - 1
    i0c = np.clip(i0, 0, n - 2)
    out = f[..., i0c] * (1.0 - w) + f[..., i0c + 1] * w
    return np.where(valid, out, 0.0)


class WorldProbe:
    """Render .gmr frames of the world at arbitrary poses, for measurements (tests, benchmarks).

    Poses are the vehicle origin (rear-axle centre) in UTM; frames come out as float64 (N, 11, 369).
    """

    def __init__(self, seed: int = 0, subsurface_params=None, radar_params=None, weather_params=None):
        from src.sim.lgpr.radar import RadarModel
        from src.sim.lgpr.subsurface import Subsurface

        self.seed = int(seed)
        self.subsurface = Subsurface(seed, subsurface_params)
        self.radar = RadarModel(radar_params)
        self.weather_params = weather_params

    def ground(self, weather: str = "clear", severity: float = 0.0):
        from src.sim.lgpr.weather import ground_state

        return ground_state(weather, severity, self.weather_params)

    def day(self, date: str):
        from src.sim.lgpr.calibration import DayCalibration

        return DayCalibration.for_date(date, self.seed, self.radar.depth, self.radar.params.n_channels)

    def frames(self, x, y, yaw, roll=None, pitch=None, weather: str = "clear", severity: float = 0.0,
               date: str = "2021-06-07", rng_seed: int = 0, kind: str = "gmr") -> np.ndarray:
        x = np.atleast_1d(np.asarray(x, dtype=np.float64))
        zeros = np.zeros_like(x)
        y, yaw = (np.broadcast_to(np.asarray(v, dtype=np.float64), x.shape) for v in (y, yaw))
        roll = zeros if roll is None else np.broadcast_to(np.asarray(roll, dtype=np.float64), x.shape)
        pitch = zeros if pitch is None else np.broadcast_to(np.asarray(pitch, dtype=np.float64), x.shape)
        day = self.day(date)
        raw = self.radar.render(self.subsurface, x, y, yaw, roll, pitch, self.ground(weather, severity), day,
                                np.random.default_rng(rng_seed))
        return (raw if kind == "gpr" else day.remove_mean(raw)).astype(np.float64)


def random_poses(n: int, seed: int = 0, extent_m: float = 3000.0, origin=(457000.0, 5430000.0)):
    """n random planar poses (x, y, yaw) scattered over a square of the world."""
    rng = np.random.default_rng(seed)
    return (origin[0] + rng.uniform(0, extent_m, n), origin[1] + rng.uniform(0, extent_m, n),
            rng.uniform(-np.pi, np.pi, n))


def synthetic_bscan(probe: WorldProbe, x0: float = 457100.0, y0: float = 5430100.0, heading: float = 0.0,
                    length_m: float = 30.0, step_m: float = 0.03, channel: int = 5, weather: str = "clear",
                    severity: float = 0.0, kind: str = "gmr", rng_seed: int = 0) -> dict:
    """A B-scan of one channel along a straight line, for plots beside a real GPR line.

    Returns image (n_bins, n_traces) float, distance_m (n_traces,), and the model's depth axis
    (depth_m, time_ns, ...) from ``src.sim.lgpr.radar.depth_axis``.
    """
    from src.sim.lgpr.radar import depth_axis

    d = np.arange(0.0, length_m, step_m)
    frames = probe.frames(x0 + d * np.cos(heading), y0 + d * np.sin(heading), np.full(d.size, heading),
                          weather=weather, severity=severity, rng_seed=rng_seed, kind=kind)
    return {"image": frames[:, channel, :].T, "distance_m": d, **depth_axis(probe.radar.params)}
