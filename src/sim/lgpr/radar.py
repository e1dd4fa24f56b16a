"""LGPR forward model: subsurface + pose + ground state + day -> int8 frames (thesis 5.4.1, 6.5.2).

Geometry (thesis 5.4.1, 6.5.2): 12 elements across a 1.52 m array make 11 channels (transmit on
one element, receive on the next), mounted at the rear of the vehicle, 32 cm above the ground.
Channel c sits at lateral offset y_c = (c - 5) * 1.52 / 11 m in the LGPR frame (x forward, y left,
z up): channel 0 is on the right of the vehicle, channel 10 on the left. The LGPR frame is
``offset_behind_axle_m`` behind the rear axle (vehicle origin), on the vehicle's centre plane.

Time/depth window (``depth_axis``): 369 bins; bin 0 is the ground-surface reflection time (the
unit's IIR filter removes the direct coupling and the ground bounce, 5.4.1); bins are spaced by
dt = 2 dz / v_nominal with v_nominal = c / sqrt(eps_nominal) and dz = depth_window_m / 369, so
the nominal depth axis spans 0..3 m ("penetrates approximately 3 m", 6.5.2). With the default
eps_nominal = 6.25 (v = 0.12 m/ns) the window is 50 ns and dt = 0.1355 ns (7.4 GS/s).

Per trace the model renders, in time bins:
  reflectivity  r = texture (a(x, y) @ B resampled by the run's time-depth stretch s)
                  + spikes of layers / rocks / roots / pipes at bin = s * depth / dz;
  wavelet       y = r (*) Ricker(f_c) in time (zero phase, f_c = 250 MHz: the 100-400 MHz band);
  array pose    each channel delayed by its height change (roll, pitch, heave) plus the snow
                delay plus the day's time-zero drift (the wavelet is placed at the delayed time,
                quantised to 1/4 bin);
  attenuation   two-way exp(-2 z / D) with skin depth D (~1 m, 5.4) and geometric spreading at
                the physical depth z = nominal depth / s, times the unit's range gain
                (compensates spreading and attenuation with a longer skin depth, capped);
  noise         receiver noise before the gain (so deep bins are noisier), snow clutter;
  sensor        per-channel gain and offset of the day, rounding and clipping to int8.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from scipy.signal import fftconvolve

from src.sim.lgpr.calibration import DayCalibration
from src.sim.lgpr.subsurface import Footprint, Subsurface
from src.sim.lgpr.weather import GroundState

C_M_PER_NS = 0.299792458


@dataclass(frozen=True)
class RadarParams:
    n_channels: int = 11
    n_bins: int = 369
    array_width_m: float = 1.52
    mount_height_m: float = 0.32
    offset_behind_axle_m: float = 1.10
    axle_height_m: float = 0.30
    depth_window_m: float = 3.0
    nominal_permittivity: float = 6.25
    wavelet_center_mhz: float = 250.0
    skin_depth_m: float = 1.0
    gain_skin_depth_m: float = 1.5
    spreading_ref_m: float = 0.4
    gain_max_db: float = 44.0
    receiver_noise: float = 0.013
    counts_per_unit: float = 6.5
    footprint_sigma0_m: float = 0.06
    footprint_spread: float = 0.10
    footprint_radius_m: float = 0.75
    footprint_side_lobe: float = 0.25
    footprint_side_sigma_m: float = 0.30
    noise_bank_rows: int = 2048


def channel_offsets(params: RadarParams | None = None) -> np.ndarray:
    """Lateral offsets y_c (m, LGPR frame, +y left) of the channels; channel 0 is rightmost."""
    p = params or RadarParams()
    pitch = p.array_width_m / p.n_channels
    return (np.arange(p.n_channels) - (p.n_channels - 1) / 2.0) * pitch


def depth_axis(params: RadarParams | None = None) -> dict:
    """The model's nominal depth axis and sampling, for plots beside real GPR lines.

    Returns depth_m (bin centres, nominal depth below the ground at eps_nominal), time_ns
    (two-way time after the ground reflection), dz_m, dt_ns, window_ns, velocity_m_per_ns,
    permittivity and wavelet_center_mhz.
    """
    p = params or RadarParams()
    dz = p.depth_window_m / p.n_bins
    v = C_M_PER_NS / np.sqrt(p.nominal_permittivity)
    depth = np.arange(p.n_bins) * dz
    return {
        "depth_m": depth, "time_ns": 2.0 * depth / v, "dz_m": dz, "dt_ns": 2.0 * dz / v,
        "window_ns": 2.0 * p.depth_window_m / v, "velocity_m_per_ns": v,
        "permittivity": p.nominal_permittivity, "wavelet_center_mhz": p.wavelet_center_mhz,
    }


def ricker(t_ns: np.ndarray, f_mhz: float) -> np.ndarray:
    a = (np.pi * f_mhz * 1e-3 * t_ns) ** 2
    return (1.0 - 2.0 * a) * np.exp(-a)


class RadarModel:
    """The forward model; one instance per process, reused for every frame."""

    def __init__(self, params: RadarParams | None = None):
        p = self.params = params or RadarParams()
        ax = depth_axis(p)
        self.dz = ax["dz_m"]
        self.dt = ax["dt_ns"]
        self.depth = ax["depth_m"]
        self.y_channels = channel_offsets(p)
        self.footprint = Footprint(p.footprint_sigma0_m, p.footprint_spread, p.footprint_radius_m,
                                   p.footprint_side_lobe, p.footprint_side_sigma_m)
        half = int(np.ceil(4.0 / (np.pi * p.wavelet_center_mhz * 1e-3) / self.dt))
        self.wavelet = ricker(np.arange(-half, half + 1) * self.dt, p.wavelet_center_mhz).astype(np.float32)
        n = p.n_bins
        self._half = half
        self._toeplitz_cache: dict = {}
        bank_rng = np.random.default_rng(0x7A15E)
        white = bank_rng.standard_normal((p.noise_bank_rows, n + 2 * half + 64)).astype(np.float32)
        bank = fftconvolve(white, self.wavelet[None, :], mode="valid", axes=1).astype(np.float32)
        bank /= bank.std()
        self._bank = sliding_window_view(bank, n, axis=1)  # (rows, offsets, n)
        self._basis_cache: dict = {}

    # -- run-level profiles --------------------------------------------------------------
    def range_gain(self) -> np.ndarray:
        """The unit's range gain versus bin (compensates spreading and most attenuation), capped."""
        p = self.params
        z = self.depth
        g = np.exp(2.0 * z / p.gain_skin_depth_m) * (1.0 + z / p.spreading_ref_m)
        return np.minimum(g, 10.0 ** (p.gain_max_db / 20.0))

    def profiles(self, ground: GroundState) -> tuple[np.ndarray, np.ndarray]:
        """(signal amplitude, receiver-noise std) per bin in counts, for a run's ground state."""
        p = self.params
        z_phys = self.depth / ground.stretch
        att = np.exp(-2.0 * z_phys / (p.skin_depth_m * ground.skin_depth_factor)) / (1.0 + z_phys / p.spreading_ref_m)
        g = self.range_gain()
        sig = p.counts_per_unit * ground.transmission * g * att
        noise = p.counts_per_unit * p.receiver_noise * g
        return sig.astype(np.float32), noise.astype(np.float32)

    def texture_basis(self, subsurface: Subsurface, stretch: float) -> np.ndarray:
        """Texture depth patterns resampled to time bins for a time-depth stretch (K, n_bins)."""
        key = (id(subsurface), round(float(stretch), 6))
        if key not in self._basis_cache:
            z_phys = self.depth / stretch
            b = subsurface.texture_basis
            self._basis_cache[key] = np.stack([np.interp(z_phys, subsurface.depth_grid, row) for row in b]).astype(np.float32)
            if len(self._basis_cache) > 64:
                self._basis_cache.pop(next(iter(self._basis_cache)))
        return self._basis_cache[key]

    # -- geometry ------------------------------------------------------------------------
    def channel_geometry(self, x, y, yaw, roll, pitch):
        """World footprints (N, C) x, y and height changes dh (N, C) of every channel.

        The array is rigid with the body: channel positions (-offset, y_c, mount - axle) in the
        vehicle frame are rotated by roll, pitch, yaw (ZYX) about the rear-axle centre.
        """
        p = self.params
        x, y, yaw, roll, pitch = (np.asarray(a, dtype=np.float64)[:, None] for a in (x, y, yaw, roll, pitch))
        vx = -p.offset_behind_axle_m
        vy = self.y_channels[None, :]
        vz = p.mount_height_m - p.axle_height_m
        cy, sy, cp, sp, cr, sr = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch), np.cos(roll), np.sin(roll)
        wx = cy * cp * vx + (cy * sp * sr - sy * cr) * vy + (cy * sp * cr + sy * sr) * vz
        wy = sy * cp * vx + (sy * sp * sr + cy * cr) * vy + (sy * sp * cr - cy * sr) * vz
        wz = -sp * vx + cp * sr * vy + cp * cr * vz
        dh = wz - vz
        return x + wx, y + wy, dh

    # -- rendering -----------------------------------------------------------------------
    SHIFT_STEPS_PER_BIN = 4  # time shifts are quantised to 1/4 bin (2 mm nominal depth)

    def toeplitz(self, q: int) -> np.ndarray:
        """Convolution matrix T[j, i] = w(i - j - q / 4): the wavelet delayed by q quarter bins."""
        t = self._toeplitz_cache.get(q)
        if t is None:
            n = self.params.n_bins
            lag = (np.arange(n)[None, :] - np.arange(n)[:, None] - q / self.SHIFT_STEPS_PER_BIN) * self.dt
            t = np.where(np.abs(lag) <= self._half * self.dt, ricker(lag, self.params.wavelet_center_mhz), 0.0)
            t = self._toeplitz_cache[q] = t.astype(np.float32)
            if len(self._toeplitz_cache) > 128:
                self._toeplitz_cache.pop(next(iter(self._toeplitz_cache)))
        return t

    def render(self, subsurface: Subsurface, x, y, yaw, roll, pitch, ground: GroundState, day: DayCalibration,
               rng: np.random.Generator, heave=None, return_float: bool = False):
        """Raw (.gpr) frames (N, C, D) int8 for vehicle poses (rear-axle centre, UTM, radians).

        ``heave`` (N,) is an optional extra body height change (m). With ``return_float`` the
        noise-free float frames (counts, before the sensor gain, offset and rounding) come too.
        """
        p = self.params
        n_c, n_d = p.n_channels, p.n_bins
        fx, fy, dh = self.channel_geometry(x, y, yaw, roll, pitch)
        if heave is not None:
            dh = dh + np.asarray(heave, dtype=np.float64)[:, None]
        n = fx.shape[0]
        n_p = n * n_c
        shift = (dh / np.sqrt(p.nominal_permittivity) + ground.delay_m) / self.dz + day.time_zero_bins[None, :]
        s = ground.stretch
        reg = subsurface.regional(fx, fy)
        coef = subsurface.texture_coefficients(fx, fy, reg).reshape(n_p, -1)
        refl = coef @ self.texture_basis(subsurface, s)  # (P, D) reflectivity in time bins
        tr, depth, amp = subsurface.reflectors(fx, fy, self.footprint, reg)
        b = depth * np.float32(s / self.dz)
        inside = (b >= 0) & (b < n_d - 1)
        tr, b, a = tr[inside], b[inside], amp[inside]
        i0 = b.astype(np.int64)
        f = (b - i0).astype(np.float32)
        flat = tr * n_d + i0
        out = refl.reshape(-1)
        np.add.at(out, flat, a * (1.0 - f))
        np.add.at(out, flat + 1, a * f)
        trace = self._convolve_shifted(refl, shift.ravel())
        sig, noise = self.profiles(ground)
        trace = trace.reshape(n, n_c, n_d)
        trace *= day.gains[:, None] * sig[None, :]
        clean = (trace / day.gains[:, None]) if return_float else None
        rx = self._noise(rng, n_p).reshape(n, n_c, n_d)
        rx *= day.gains[:, None] * noise[None, :]
        trace += rx
        if ground.clutter > 0:
            env = (p.counts_per_unit * ground.clutter * np.exp(-self.depth / ground.clutter_depth_m)).astype(np.float32)
            clutter = self._noise(rng, n_p).reshape(n, n_c, n_d)
            clutter *= day.gains[:, None] * env[None, :]
            trace += clutter
        trace += day.offset[None, :, :]
        np.rint(trace, out=trace)
        np.clip(trace, -128, 127, out=trace)
        raw = trace.astype(np.int8)
        if return_float:
            return raw, clean
        return raw

    def _convolve_shifted(self, refl: np.ndarray, shift: np.ndarray) -> np.ndarray:
        """Wavelet convolution with each trace delayed by its own shift (bins): traces sorted by
        quantised shift, one matrix product per distinct shift."""
        q = np.rint(shift * self.SHIFT_STEPS_PER_BIN).astype(np.int64)
        if q.min() == q.max():
            return refl @ self.toeplitz(int(q[0]))
        order = np.argsort(q, kind="stable")
        qs = q[order]
        sorted_refl = refl[order]
        res = np.empty_like(refl)
        starts = np.flatnonzero(np.r_[True, qs[1:] != qs[:-1]])
        ends = np.r_[starts[1:], qs.size]
        for a, b in zip(starts, ends):
            np.matmul(sorted_refl[a:b], self.toeplitz(int(qs[a])), out=res[a:b])
        out = np.empty_like(refl)
        out[order] = res
        return out

    def _noise(self, rng: np.random.Generator, count: int) -> np.ndarray:
        """``count`` band-limited unit-std noise traces (a fresh array): random rows and offsets of the bank."""
        rows = rng.integers(0, self._bank.shape[0], count)
        offs = rng.integers(0, self._bank.shape[1], count)
        return self._bank[rows, offs]
