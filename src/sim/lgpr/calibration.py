"""Per-day sensor state of the LGPR unit and its calibration mean (thesis 5.4.2, 6.5.4).

The unit's channels have gains, DC biases and a direct-coupling background (the ringing of the
transmit pulse leaking into the first bins) that drift with temperature; the thesis recalibrates
daily ("necessary to compensate for thermal expansion"), the calibration pulsing each element
and recording the mean so that stored frames are mean-centred. Here a ``DayCalibration`` is the
state of one day, drawn from a hash of the date: per-channel gain, bias, background pattern and
a small time-zero offset (thermal expansion of the cables, not removed by mean-centring), plus
the calibration mean the unit records that morning (the true offset + a small estimation error).

``.gpr`` (raw) frames contain the offset; ``.gmr`` = raw - calibration mean, rounded and clipped
to int8. The gains and the time-zero offset survive calibration, as on the real unit.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class DriftParams:
    gain_drift_std: float = 0.05
    bias_std_counts: float = 12.0
    background_counts: float = 30.0
    background_decay_m: float = 0.10
    background_drift: float = 0.10
    time_zero_drift_bins: float = 0.25
    calibration_error_counts: float = 0.4


def _date_seed(date: str, seed: int) -> list[int]:
    digest = hashlib.sha256(f"{date}|{int(seed)}".encode()).digest()
    return [int.from_bytes(digest[i:i + 4], "little") for i in range(0, 16, 4)]


@dataclass(frozen=True)
class DayCalibration:
    date: str
    gains: np.ndarray  # (C,)
    offset: np.ndarray  # (C, D) bias + direct coupling background, counts
    time_zero_bins: np.ndarray  # (C,)
    mean: np.ndarray  # (C, D) recorded calibration mean, counts

    @classmethod
    def for_date(cls, date: str, seed: int, depth_m: np.ndarray, n_channels: int = 11,
                 params: DriftParams | None = None) -> "DayCalibration":
        """The sensor state on ``date`` (any string, e.g. '2021-03-04') for world ``seed``."""
        p = params or DriftParams()
        factory = np.random.default_rng([int(seed), 0xCA1])  # fixed per unit, drifts per day
        day = np.random.default_rng(_date_seed(date, seed))
        c = n_channels
        base_bg = factory.uniform(0.7, 1.3, c)[:, None] * np.exp(-depth_m / p.background_decay_m)[None, :] \
            * np.cos(2 * np.pi * depth_m / 0.12 + factory.uniform(0, 2 * np.pi, c)[:, None])
        bg = p.background_counts * base_bg * (1.0 + p.background_drift * day.standard_normal(c))[:, None]
        bias = p.bias_std_counts * (0.5 * factory.standard_normal(c) + day.standard_normal(c))
        ramp = day.uniform(-3.0, 3.0, c)[:, None] * (depth_m[None, :] / depth_m[-1])  # slow temperature tilt
        offset = bias[:, None] + bg + ramp
        gains = 1.0 + p.gain_drift_std * day.standard_normal(c)
        t0 = p.time_zero_drift_bins * day.standard_normal() * np.ones(c) + 0.2 * p.time_zero_drift_bins * day.standard_normal(c)
        mean = offset + p.calibration_error_counts * day.standard_normal(offset.shape)
        return cls(date, gains.astype(np.float32), offset.astype(np.float32), t0.astype(np.float32), mean.astype(np.float32))

    def remove_mean(self, raw: np.ndarray) -> np.ndarray:
        """.gmr from .gpr: raw - calibration mean, rounded and clipped to int8."""
        out = raw.astype(np.float32) - self.mean
        np.rint(out, out=out)
        np.clip(out, -128, 127, out=out)
        return out.astype(np.int8)
