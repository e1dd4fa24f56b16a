"""Time synchronisation of the GROUNDED sensor streams (thesis 6.5.3).

(a) Vehicle sensors (GPS, odometry, camera, lidar) carry CAR_PC system times s_sys. The GPS
    receiver logs reference pairs (t_sys, t_gps) at 100 Hz; Eq. 6.3 maps each s_sys to GPS time by
    linear interpolation between the enclosing consecutive pairs i, i+1:

        s_gps = t_gps^i + (s_sys - t_sys^i) / (t_sys^{i+1} - t_sys^i) * (t_gps^{i+1} - t_gps^i)

(b) The LGPR stream (recorded on a separate computer) is at a fixed rate (~126 Hz) and carries
    positions from the LGPR unit's own GPS. Frame k is at GPS time ``offset + k / rate``. Both the
    LGPR positions and the RTK positions are differentiated with a centred Savitzky-Golay filter;
    the offset maximising the Pearson correlation between the two velocity (or speed) signals is
    found by a coarse grid search refined with bounded scalar optimisation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize_scalar
from scipy.signal import savgol_filter

from src.data.grounded.csvio import Table
from src.data.grounded.errors import GroundedFormatError
from src.geometry.frames import LGPR_RATE_HZ


def _strictly_increasing(name: str, t: np.ndarray, source) -> None:
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        i = int(bad[0])
        raise GroundedFormatError(source, f"{name} not strictly increasing at index {i + 1} "
                                          f"({t[i]!r} then {t[i + 1]!r})", field=name,
                                  expected="strictly increasing reference times")


def sys_to_gps(s_sys, t_sys, t_gps, extrapolate: bool = False, source=None) -> np.ndarray:
    """Eq. 6.3: map system times ``s_sys`` to GPS time with the reference pairs (t_sys, t_gps).

    Queries outside [t_sys[0], t_sys[-1]] raise unless ``extrapolate`` (then the first/last pair
    segment is extended). Non-monotonic reference times raise GroundedFormatError.
    """
    s = np.asarray(s_sys, dtype=np.float64)
    ts = np.asarray(t_sys, dtype=np.float64).reshape(-1)
    tg = np.asarray(t_gps, dtype=np.float64).reshape(-1)
    if ts.shape != tg.shape or ts.size < 2:
        raise ValueError(f"need >= 2 reference pairs of equal length, got {ts.size} t_sys and {tg.size} t_gps")
    if not (np.all(np.isfinite(ts)) and np.all(np.isfinite(tg))):
        raise GroundedFormatError(source, "reference pairs contain NaN/inf", expected="finite times")
    _strictly_increasing("t_sys", ts, source)
    _strictly_increasing("t_gps", tg, source)
    if not extrapolate and s.size and (s.min() < ts[0] or s.max() > ts[-1]):
        raise ValueError(f"system times [{s.min():.6f}, {s.max():.6f}] leave the reference span "
                         f"[{ts[0]:.6f}, {ts[-1]:.6f}]; pass extrapolate=True to extend the end segments")
    i = np.clip(np.searchsorted(ts, s, side="right") - 1, 0, ts.size - 2)
    return tg[i] + (s - ts[i]) / (ts[i + 1] - ts[i]) * (tg[i + 1] - tg[i])


@dataclass(frozen=True)
class OffsetResult:
    """LGPR frame k is at GPS time ``offset + k / rate_hz``; ``correlation`` is the Pearson r there."""

    offset: float
    correlation: float
    rate_hz: float
    n_overlap: int

    def timestamps(self, n_frames: int) -> np.ndarray:
        return lgpr_frame_times(n_frames, self.offset, self.rate_hz)


def lgpr_frame_times(n_frames: int, offset: float, rate_hz: float = LGPR_RATE_HZ) -> np.ndarray:
    return offset + np.arange(int(n_frames), dtype=np.float64) / rate_hz


def _odd_window(window_s: float, dt: float, polyorder: int, n: int) -> int:
    w = max(int(round(window_s / dt)) | 1, polyorder + 2 | 1)
    if w > n:
        w = n if n % 2 else n - 1
    if w <= polyorder:
        raise ValueError(f"{n} samples are too few for a Savitzky-Golay window with polyorder {polyorder}")
    return w


def savgol_velocity(xy: np.ndarray, dt: float, window_s: float = 1.0, polyorder: int = 2) -> np.ndarray:
    """Centred Savitzky-Golay first derivative of uniformly sampled (N, D) positions."""
    xy = np.asarray(xy, dtype=np.float64)
    w = _odd_window(window_s, dt, polyorder, xy.shape[0])
    return savgol_filter(xy, w, polyorder, deriv=1, delta=dt, axis=0)


def _pearson(a: np.ndarray, b: np.ndarray) -> float:
    a = a - a.mean()
    b = b - b.mean()
    den = np.sqrt(np.dot(a, a) * np.dot(b, b))
    return float(np.dot(a, b) / den) if den > 0 else 0.0


def estimate_lgpr_offset(lgpr_xy, gps_t, gps_xy, rate_hz: float = LGPR_RATE_HZ, bounds=None,
                         signal: str = "velocity", window_s: float = 1.0, polyorder: int = 2,
                         min_overlap: float = 0.5, coarse_step: float | None = None) -> OffsetResult:
    """Find the GPS time of LGPR frame 0 by velocity correlation (thesis 6.5.3).

    Args:
        lgpr_xy: (N, 2) positions of the LGPR frames from the LGPR unit's GPS (UTM metres).
        gps_t, gps_xy: RTK times (M,) and (M, 2) UTM positions.
        rate_hz: the LGPR frame rate.
        bounds: (lo, hi) search range for the offset; default: every offset with at least
            ``min_overlap`` of the LGPR stream inside the RTK span.
        signal: 'velocity' (vx and vy concatenated) or 'speed' (|v|, invariant to heading).
        coarse_step: grid step of the coarse search (default window_s / 4, at most 4000 points).
    """
    if signal not in ("velocity", "speed"):
        raise ValueError(f"signal must be 'velocity' or 'speed', got {signal!r}")
    lgpr_xy = np.asarray(lgpr_xy, dtype=np.float64)
    gps_t = np.asarray(gps_t, dtype=np.float64)
    gps_xy = np.asarray(gps_xy, dtype=np.float64)
    for name, arr in (("lgpr_xy", lgpr_xy), ("gps_t", gps_t), ("gps_xy", gps_xy)):
        if not np.all(np.isfinite(arr)):
            raise GroundedFormatError(None, f"{name} contains NaN/inf", field=name, expected="finite values")
    _strictly_increasing("gps timestamp", gps_t, None)
    n = lgpr_xy.shape[0]
    # Resample RTK onto a uniform grid so the Savitzky-Golay filter sees a constant step.
    dt_g = float(np.median(np.diff(gps_t)))
    grid = np.arange(gps_t[0], gps_t[-1] + 0.5 * dt_g, dt_g)
    grid = grid[grid <= gps_t[-1]]
    g_xy = np.column_stack([np.interp(grid, gps_t, gps_xy[:, k]) for k in range(2)])
    v_gps = savgol_velocity(g_xy, dt_g, window_s, polyorder)
    v_lgpr = savgol_velocity(lgpr_xy, 1.0 / rate_hz, window_s, polyorder)
    if signal == "speed":
        v_gps = np.linalg.norm(v_gps, axis=1, keepdims=True)
        v_lgpr = np.linalg.norm(v_lgpr, axis=1, keepdims=True)
    tau = np.arange(n) / rate_hz
    duration = tau[-1]
    need = max(int(np.ceil(min_overlap * n)), 2 * polyorder + 3)
    if bounds is None:
        bounds = (grid[0] - (1.0 - min_overlap) * duration, grid[-1] - min_overlap * duration)
    lo, hi = float(bounds[0]), float(bounds[1])
    if not hi > lo:
        raise ValueError(f"empty offset search range [{lo}, {hi}]: the LGPR stream ({duration:.1f} s) "
                         f"does not overlap the GPS span enough")

    def corr(d: float) -> tuple[float, int]:
        q = tau + d
        m = (q >= grid[0]) & (q <= grid[-1])
        k = int(np.count_nonzero(m))
        if k < need:
            return -1.0, k
        a = v_lgpr[m].T.ravel()
        b = np.concatenate([np.interp(q[m], grid, v_gps[:, j]) for j in range(v_gps.shape[1])])
        return _pearson(a, b), k

    step = coarse_step if coarse_step is not None else window_s / 4.0
    step = max(step, (hi - lo) / 4000.0)
    candidates = np.arange(lo, hi + 0.5 * step, step)
    scores = np.array([corr(d)[0] for d in candidates])
    if scores.max() <= -1.0:
        raise ValueError(f"no offset in [{lo:.3f}, {hi:.3f}] overlaps {min_overlap:.0%} of the LGPR stream with the GPS span")
    best = float(candidates[int(np.argmax(scores))])
    res = minimize_scalar(lambda d: -corr(d)[0], bounds=(max(lo, best - step), min(hi, best + step)),
                          method="bounded", options={"xatol": 1e-4})
    offset = float(res.x) if -res.fun >= scores.max() else best
    r, k = corr(offset)
    return OffsetResult(offset=offset, correlation=r, rate_hz=float(rate_hz), n_overlap=k)


def synchronise_lgpr(lgpr_index: Table, gps: Table, rate_hz: float = LGPR_RATE_HZ, **kwargs) -> tuple[OffsetResult, Table]:
    """Estimate the LGPR offset from frames.csv's lgpr_utm_x/y and gps.csv's utm_x/y, and return
    a copy of ``lgpr_index`` whose timestamp column is the GPS-clock time of each frame."""
    for col in ("lgpr_utm_x", "lgpr_utm_y"):
        if col not in lgpr_index:
            raise GroundedFormatError(lgpr_index.source, f"column {col!r} is absent", field=col,
                                      expected="frames.csv with lgpr_utm_x, lgpr_utm_y to synchronise")
    result = estimate_lgpr_offset(np.column_stack([lgpr_index["lgpr_utm_x"], lgpr_index["lgpr_utm_y"]]),
                                  gps["timestamp"], np.column_stack([gps["utm_x"], gps["utm_y"]]),
                                  rate_hz=rate_hz, **kwargs)
    arr = lgpr_index.array.copy()
    arr[:, lgpr_index.columns.index("timestamp")] = result.timestamps(len(lgpr_index))
    return result, Table(lgpr_index.columns, arr, lgpr_index.source, lgpr_index.line0)
