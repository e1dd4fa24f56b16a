"""B-scan statistics for comparing synthetic LGPR data with real GPR lines (thesis 5.4).

A B-scan is an (n_traces, n_samples) array: traces along the track, samples along two-way time
(depth). Two statistics summarise what a localizer sees:

- the along-track autocorrelation length: how far the vehicle must move before a trace stops
  resembling the last one (the thesis's sensor resolves 20-30 cm structure, 5.4);
- the depth (vertical) amplitude spectrum: the band the radar wavelet occupies (100-400 MHz
  for the thesis's LGPR, around 400 MHz for the 400 MHz GSSI antenna).
"""

from __future__ import annotations

import numpy as np

INV_E = float(np.exp(-1.0))


def _as_bscan(traces, name: str = "traces") -> np.ndarray:
    a = np.asarray(traces, dtype=float)
    if a.ndim != 2 or a.shape[0] < 2 or a.shape[1] < 2:
        raise ValueError(f"{name}: got shape {a.shape}; expected an (n_traces >= 2, n_samples >= 2) array")
    if not np.isfinite(a).all():
        raise ValueError(f"{name}: contains NaN or inf; expected finite amplitudes")
    return a


def remove_mean_trace(traces) -> np.ndarray:
    """Subtract the mean trace (background removal): what stays is what changes along the track."""
    a = _as_bscan(traces)
    return a - a.mean(axis=0, keepdims=True)


def resample_along_track(traces, distance_m, spacing_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Linearly resample traces recorded at increasing along-track ``distance_m`` onto a uniform
    grid of ``spacing_m``; returns (resampled traces, grid distances)."""
    a = _as_bscan(traces)
    d = np.asarray(distance_m, dtype=float)
    if d.shape != (a.shape[0],):
        raise ValueError(f"distance_m: got shape {d.shape}; expected ({a.shape[0]},), one distance per trace")
    if not np.all(np.diff(d) > 0):
        raise ValueError("distance_m: expected strictly increasing distances (drop stationary traces first)")
    if not spacing_m > 0:
        raise ValueError(f"spacing_m: got {spacing_m}; expected a positive spacing in metres")
    grid = np.arange(d[0], d[-1] + 1e-9, spacing_m)
    idx = np.interp(grid, d, np.arange(d.size))
    i0 = np.clip(np.floor(idx).astype(int), 0, d.size - 2)
    w = (idx - i0)[:, None]
    return (1 - w) * a[i0] + w * a[i0 + 1], grid


def along_track_autocorrelation(traces, max_lag: int | None = None) -> np.ndarray:
    """Normalised along-track autocorrelation r(k), k = 0..max_lag traces, of the B-scan after
    removing the mean trace: r(k) = mean_i <x_i, x_(i+k)> / mean_i <x_i, x_i> (each lag averaged
    over the n - k pairs it has, summed over all samples). r(0) = 1."""
    x = remove_mean_trace(traces)
    n = x.shape[0]
    max_lag = n - 1 if max_lag is None else int(min(max_lag, n - 1))
    size = 1 << int(np.ceil(np.log2(2 * n)))
    spec = np.fft.rfft(x, n=size, axis=0)
    acf = np.fft.irfft(np.abs(spec) ** 2, n=size, axis=0)[: max_lag + 1].sum(axis=1)
    acf /= n - np.arange(max_lag + 1)
    if acf[0] <= 0:
        raise ValueError("traces: all traces equal the mean trace; expected along-track variation")
    return acf / acf[0]


def autocorrelation_length(r, spacing_m: float) -> float:
    """Distance (m) at which r first falls to 1/e, linearly interpolated between lags; NaN if it
    never does within the lags given."""
    r = np.asarray(r, dtype=float)
    below = np.flatnonzero(r <= INV_E)
    if below.size == 0:
        return float("nan")
    k = int(below[0])
    if k == 0:
        return 0.0
    frac = (r[k - 1] - INV_E) / (r[k - 1] - r[k])
    return float((k - 1 + frac) * spacing_m)


def depth_amplitude_spectrum(traces, sample_interval_ns: float) -> tuple[np.ndarray, np.ndarray]:
    """Mean amplitude spectrum along the time axis: each trace loses its mean, is Hann-windowed
    and Fourier transformed; |X(f)| is averaged over traces. Returns (frequency in MHz, amplitude)."""
    a = _as_bscan(traces)
    if not sample_interval_ns > 0:
        raise ValueError(f"sample_interval_ns: got {sample_interval_ns}; expected a positive interval")
    a = (a - a.mean(axis=1, keepdims=True)) * np.hanning(a.shape[1])
    amp = np.abs(np.fft.rfft(a, axis=1)).mean(axis=0)
    f_mhz = np.fft.rfftfreq(a.shape[1], d=sample_interval_ns) * 1e3  # 1/ns = 1 GHz
    return f_mhz, amp


def spectrum_summary(f_mhz, amp) -> dict[str, float]:
    """Peak frequency and the -6 dB band (amplitude >= half the peak, contiguous around the
    peak), in MHz. The DC bin is ignored. (No centroid: the flat noise floor up to Nyquist,
    3.7 GHz for the synthetic world and 5.3 GHz for the DZT, would dominate it.)"""
    f = np.asarray(f_mhz, dtype=float)[1:]
    a = np.asarray(amp, dtype=float)[1:]
    p = int(np.argmax(a))
    half = a >= 0.5 * a[p]
    lo = p
    while lo > 0 and half[lo - 1]:
        lo -= 1
    hi = p
    while hi < a.size - 1 and half[hi + 1]:
        hi += 1
    return {
        "peak_mhz": float(f[p]),
        "band_low_mhz": float(f[lo]),
        "band_high_mhz": float(f[hi]),
    }


def prepare_bscan(traces, skip_samples: int = 0) -> np.ndarray:
    """Drop ``skip_samples`` leading non-radar samples (the DZT scan words) and remove each
    trace's DC offset, so that real and synthetic B-scans enter the statistics alike."""
    a = _as_bscan(traces)
    if not 0 <= skip_samples < a.shape[1] - 1:
        raise ValueError(f"skip_samples: got {skip_samples}; expected 0..{a.shape[1] - 2}")
    a = a[:, skip_samples:]
    return a - a.mean(axis=1, keepdims=True)
