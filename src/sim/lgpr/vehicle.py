"""How a human drives a route, and what the car's sensors record of it (thesis 6.3, 6.4.2, 6.5).

``drive`` turns a route centreline, a lane and a direction into a continuous trajectory of the
vehicle origin (rear-axle centre, REP-103): lane offset (right-hand traffic on a two-lane road,
lane width ~3.5 m; 'center' straddles the divider; 'changing' picks lanes at random and moves
between them with smooth manoeuvres, 6.3.2), slow human lateral wander, a speed profile (rolling
start, accelerate to a road-type cruise speed, slow for curves by a lateral-acceleration limit),
body roll and pitch from the accelerations plus suspension vibration and heave.

``record`` samples the sensors of the GROUNDED platform (6.5.2) from that trajectory:
- gps.csv: RTK-INS truth at 100 Hz, pose of the vehicle origin (the INS reports at the vehicle
  reference), ~2 cm slowly varying error, vehicle-frame velocity and body rates;
- LGPR frame times at 126 Hz, and the LGPR unit's own (uncorrected) GPS fix of the array centre
  with metre-level, slowly varying, bounded error (5.4.2, 5.7.1, 6.5.3; ``lgpr_gps_error``)
  -> lgpr_gps columns. It is a GPS, so nothing about it depends on the weather;
- encoder.csv: left/right rear wheel total distance with per-wheel scale error and resolution;
- imu.csv: specific force and body rates with per-run bias and noise, orientation quaternion
  (INS with magnetometer: absolute yaw, 5.4.3) with a small slow heading error;
- odom.csv: a simple dead-reckoned estimate relative to the start frame (encoder speed, gyro yaw
  rate blended with the IMU heading by a complementary filter). The real EKF is in
  ``src.runtime.ekf``; this is only the convenience file of 6.4.2.
Terrain is flat: roll and pitch are body motion relative to the road.
"""

from __future__ import annotations

import calendar
import time as _time
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.signal import lfilter
from scipy.spatial.transform import Rotation

from src.geometry.angles import wrap_to_pi
from src.geometry.frames import GPS_RATE_HZ, LGPR_RATE_HZ
from src.geometry.rotations import quat_from_rpy
from src.geometry.utm import utm_to_lonlat
from src.sim.lgpr.routes import Route, heading_curvature, resample_polyline

GRAVITY = 9.80665


@dataclass(frozen=True)
class VehicleParams:
    lane_width_m: float = 3.5
    wander_std_m: tuple = (0.10, 0.20)
    wander_length_m: float = 35.0
    cruise_speed_mps: tuple = (("urban", 9.0), ("rural", 13.5), ("highway", 22.0))
    speed_variation: float = 0.05
    start_speed_fraction: float = 0.55
    accel_mps2: float = 1.2
    decel_mps2: float = 2.0
    lateral_accel_mps2: float = 2.0
    lane_hold_m: tuple = (30.0, 70.0)
    lane_change_m: tuple = (25.0, 40.0)
    roll_per_lateral_accel: float = 0.0087
    pitch_per_accel: float = 0.005
    body_vibration_rad: float = 0.0025
    body_vibration_hz: float = 1.5
    heave_std_m: float = 0.004
    track_width_m: float = 1.48


@dataclass(frozen=True)
class SensorParams:
    gps_rate_hz: float = GPS_RATE_HZ
    lgpr_rate_hz: float = LGPR_RATE_HZ
    imu_rate_hz: float = 100.0
    encoder_rate_hz: float = 100.0
    lgpr_start_delay_s: float = 0.25
    rtk_error_m: float = 0.02
    rtk_error_highway_m: float = 0.02
    rtk_error_tau_s: float = 2.0
    rtk_yaw_error_rad: float = 0.001
    velocity_noise_mps: float = 0.02
    rate_noise_rps: float = 0.001
    lgpr_gps_error_m: float = 1.2
    lgpr_gps_error_tau_s: float = 40.0
    lgpr_gps_error_max_m: float = 2.0
    lgpr_gps_yaw_error_rad: float = 0.02
    encoder_scale_error: float = 0.004
    encoder_resolution_m: float = 0.01
    imu_accel_bias: float = 0.05
    imu_accel_noise: float = 0.03
    imu_gyro_bias: float = 0.002
    imu_gyro_noise: float = 0.003
    imu_yaw_error_rad: float = 0.005
    odom_heading_blend_s: float = 30.0


@dataclass
class Trajectory:
    """Vehicle-origin states on a dense time grid (s from the run start)."""

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray  # unwrapped
    v: np.ndarray
    a_long: np.ndarray
    curvature: np.ndarray
    roll: np.ndarray
    pitch: np.ndarray
    heave: np.ndarray
    dist_left: np.ndarray
    dist_right: np.ndarray
    lane_offset: np.ndarray  # lateral offset from the centreline, + left of the driving direction

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    @property
    def length_m(self) -> float:
        return float(0.5 * (self.dist_left[-1] + self.dist_right[-1]))

    def at(self, times: np.ndarray, names: tuple[str, ...]) -> dict[str, np.ndarray]:
        tq = np.clip(np.asarray(times, dtype=np.float64), self.t[0], self.t[-1])
        return {n: np.interp(tq, self.t, getattr(self, n)) for n in names}


def smooth_noise(rng: np.random.Generator, n: int, sigma_samples: float) -> np.ndarray:
    """Gaussian-smoothed white noise of length n with unit (ensemble) standard deviation.

    Very smooth noise is drawn on a coarser grid (at least 8 coarse samples per sigma) and
    linearly interpolated, which keeps the cost linear in n.
    """
    sigma = max(sigma_samples, 1e-3)
    step = max(1, int(sigma // 8))
    m = n // step + 2
    sc = sigma / step
    pad = int(4 * sc) + 1
    w = gaussian_filter1d(rng.standard_normal(m + 2 * pad), sc)[pad:pad + m]
    impulse = np.zeros(2 * pad + 1)
    impulse[pad] = 1.0
    w /= np.linalg.norm(gaussian_filter1d(impulse, sc))
    if step == 1:
        return w[:n]
    return np.interp(np.arange(n) / step, np.arange(m), w)


def slow_error(rng: np.random.Generator, t: np.ndarray, sigma: float, tau: float) -> np.ndarray:
    """Smooth, slowly varying error at uniformly spaced times t: std sigma, correlation time ~tau."""
    if t.size < 2:
        return sigma * rng.standard_normal(t.size)
    return sigma * smooth_noise(rng, t.size, 0.5 * tau / (t[1] - t[0]))


def lgpr_gps_error(rng: np.random.Generator, t: np.ndarray, rms_m: float, tau_s: float, max_m: float) -> np.ndarray:
    """Horizontal error (N, 2) of the LGPR unit's uncorrected GPS at uniformly spaced times ``t``.

    An uncorrected single-frequency fix wanders slowly (atmospheric delay, ephemeris and multipath
    errors decorrelate over tens of seconds to minutes), so each axis is a smooth Gaussian process
    with correlation time ~``tau_s``; ``rms_m`` is the horizontal (2-D) RMS, i.e. each axis has
    std ``rms_m / sqrt(2)``. A receiver's position never wanders arbitrarily far from the truth
    (its tail is set by its accuracy class), so the radius r is softly saturated at ``max_m``:
    r' = r / (1 + (r / max_m)^4)^(1/4), which is ~r well below ``max_m``, smooth, monotone and
    always < ``max_m``.
    """
    if rms_m <= 0.0:
        return np.zeros((t.size, 2))
    if max_m <= 0.0:
        raise ValueError(f"sensors.lgpr_gps_error_max_m: {max_m}, expected > 0 (metres)")
    axis = rms_m / np.sqrt(2.0)
    e = np.stack([slow_error(rng, t, axis, tau_s), slow_error(rng, t, axis, tau_s)], axis=1)
    r = np.linalg.norm(e, axis=1, keepdims=True)
    return e / (1.0 + (r / max_m) ** 4) ** 0.25


def lane_offsets(s: np.ndarray, lane: str, params: VehicleParams, rng: np.random.Generator) -> np.ndarray:
    """Lateral offset (+ left of the driving direction) of the lane centre along arc length s."""
    half = params.lane_width_m / 2.0
    fixed = {"right": -half, "left": half, "center": 0.0}
    if lane in fixed:
        return np.full(s.size, fixed[lane])
    if lane != "changing":
        raise ValueError(f"lane must be one of left, center, right, changing; got {lane!r}")
    levels = np.array([-half, 0.0, half])
    cur = int(rng.integers(3))
    out = np.full(s.size, levels[cur])
    pos = rng.uniform(0.3, 1.0) * params.lane_hold_m[1]
    while pos < s[-1]:
        nxt = int(rng.choice([k for k in range(3) if k != cur]))
        length = rng.uniform(*params.lane_change_m)
        u = np.clip((s - pos) / length, 0.0, 1.0)
        blend = u * u * u * (10.0 - 15.0 * u + 6.0 * u * u)  # quintic smoothstep: zero lateral accel at both ends
        seg = s >= pos
        out[seg] = levels[cur] + (levels[nxt] - levels[cur]) * blend[seg]
        cur = nxt
        pos += length + rng.uniform(*params.lane_hold_m)
    return out


def drive(route: Route, lane: str, direction: int, road_type: str, params: VehicleParams,
          rng: np.random.Generator, rate_hz: float = 500.0) -> Trajectory:
    """A human drive of ``route`` in ``lane`` (direction 1: along the stored centreline, -1: reversed)."""
    if direction not in (1, -1):
        raise ValueError(f"direction must be 1 or -1, got {direction!r}")
    xy = route.xy if direction == 1 else route.xy[::-1]
    s = route.s
    heading, _ = heading_curvature(xy, s)
    normal = np.stack([-np.sin(heading), np.cos(heading)], axis=1)
    step = float(s[1] - s[0])
    wander = rng.uniform(*params.wander_std_m) * smooth_noise(rng, s.size, params.wander_length_m / step / 2.0)
    offset = lane_offsets(s, lane, params, rng) + wander
    path, sig = resample_polyline(xy + normal * offset[:, None], step, 0.0)
    offset_on_path = np.interp(np.linspace(0, 1, sig.size), np.linspace(0, 1, s.size), offset)
    psi, kappa = heading_curvature(path, sig)
    kappa = gaussian_filter1d(kappa, 1.0 / step)
    cruise = dict(params.cruise_speed_mps)
    if road_type not in cruise:
        raise ValueError(f"no cruise speed for road type {road_type!r}; have {sorted(cruise)}")
    v_cruise = cruise[road_type] * (1.0 + params.speed_variation * smooth_noise(rng, sig.size, 60.0 / step))
    v_lim = np.minimum(v_cruise, np.sqrt(params.lateral_accel_mps2 / np.maximum(np.abs(kappa), 1e-6)))
    v = v_lim.copy()
    v[0] = min(v[0], params.start_speed_fraction * v_cruise[0])
    ds = np.diff(sig)
    for i in range(1, v.size):
        v[i] = min(v[i], np.sqrt(v[i - 1] ** 2 + 2 * params.accel_mps2 * ds[i - 1]))
    for i in range(v.size - 2, -1, -1):
        v[i] = min(v[i], np.sqrt(v[i + 1] ** 2 + 2 * params.decel_mps2 * ds[i]))
    t_sig = np.r_[0.0, np.cumsum(ds / (0.5 * (v[1:] + v[:-1])))]
    t = np.arange(0.0, t_sig[-1], 1.0 / rate_hz)
    sq = np.interp(t, t_sig, sig)
    x = np.interp(sq, sig, path[:, 0])
    y = np.interp(sq, sig, path[:, 1])
    yaw = np.interp(sq, sig, psi)
    k = np.interp(sq, sig, kappa)
    vt = np.interp(t, t_sig, v)
    a_long = gaussian_filter1d(np.gradient(vt, t), 0.05 * rate_hz)
    a_lat = vt * vt * k
    lag = 0.15 * rate_hz  # body dynamics lag behind the accelerations
    vib = params.body_vibration_rad
    sig_t = rate_hz / (2 * np.pi * params.body_vibration_hz)
    roll = gaussian_filter1d(params.roll_per_lateral_accel * a_lat, lag) + vib * smooth_noise(rng, t.size, sig_t)
    pitch = gaussian_filter1d(-params.pitch_per_accel * a_long, lag) + vib * smooth_noise(rng, t.size, sig_t)
    heave = params.heave_std_m * smooth_noise(rng, t.size, sig_t)
    b = params.track_width_m / 2.0
    dsq = np.r_[0.0, np.diff(sq)]
    dist_left = np.cumsum(dsq * (1.0 - k * b))
    dist_right = np.cumsum(dsq * (1.0 + k * b))
    return Trajectory(t, x, y, yaw, vt, a_long, k, roll, pitch, heave, dist_left, dist_right,
                      np.interp(sq, sig, offset_on_path))


def epoch_seconds(date: str, hour: float) -> float:
    """Seconds since 1970 (UTC, used as the GPS clock here) at ``hour`` on ``date`` 'YYYY-MM-DD'."""
    return calendar.timegm(_time.strptime(date, "%Y-%m-%d")) + hour * 3600.0


@dataclass
class Recording:
    """Everything a run writes except the LGPR frames themselves (those need the radar)."""

    lgpr_t: np.ndarray  # (N,) timestamps
    lgpr_pose: dict  # x, y, yaw, roll, pitch, heave at LGPR times (truth, vehicle origin)
    lgpr_gps: np.ndarray  # (N, 3) lgpr_utm_x, lgpr_utm_y, lgpr_yaw
    gps: np.ndarray  # (M, 17) layout.GPS_COLUMNS
    encoder: np.ndarray  # (K, 3)
    imu: np.ndarray  # (L, 11)
    odom: np.ndarray  # (J, 8)
    duration: float
    length_m: float


def _body_rates(roll, pitch, yaw, t):
    dr, dp, dy = (np.gradient(a, t) for a in (roll, pitch, yaw))
    wx = dr - dy * np.sin(pitch)
    wy = dp * np.cos(roll) + dy * np.cos(pitch) * np.sin(roll)
    wz = -dp * np.sin(roll) + dy * np.cos(pitch) * np.cos(roll)
    return np.stack([wx, wy, wz], axis=1)


def record(traj: Trajectory, route: Route, road_type: str, t0: float, lgpr_offset_m: float,
           params: SensorParams, rng: np.random.Generator) -> Recording:
    """Sample every sensor of a run; timestamps are ``t0`` + seconds from the run start."""
    p = params
    T = traj.duration
    # --- RTK-INS truth (vehicle origin) -------------------------------------------------------
    tg = np.arange(0.0, T, 1.0 / p.gps_rate_hz)
    st = traj.at(tg, ("x", "y", "yaw", "roll", "pitch", "v", "heave"))
    err = p.rtk_error_highway_m if road_type == "highway" else p.rtk_error_m
    ex, ey, ez = (slow_error(rng, tg, err, p.rtk_error_tau_s) for _ in range(3))
    gx, gy = st["x"] + ex, st["y"] + ey
    gz = route.altitude_m + st["heave"] + 1.5 * ez
    gyaw = st["yaw"] + slow_error(rng, tg, p.rtk_yaw_error_rad, p.rtk_error_tau_s)
    lon, lat = utm_to_lonlat(gx, gy, route.epsg)
    q = quat_from_rpy(st["roll"], st["pitch"], wrap_to_pi(gyaw))
    rates = _body_rates(st["roll"], st["pitch"], st["yaw"], tg) + p.rate_noise_rps * rng.standard_normal((tg.size, 3))
    vel = np.stack([st["v"], np.zeros_like(tg), np.zeros_like(tg)], axis=1) + p.velocity_noise_mps * rng.standard_normal((tg.size, 3))
    gps = np.column_stack([tg + t0, lon, lat, gz, gx, gy, gz, q, vel, rates])
    # --- LGPR frame times, truth at them, and the unit's own GPS ---------------------------
    tl = np.arange(p.lgpr_start_delay_s, tg[-1] - 0.02, 1.0 / p.lgpr_rate_hz)
    pose = traj.at(tl, ("x", "y", "yaw", "roll", "pitch", "heave"))
    cx = pose["x"] - lgpr_offset_m * np.cos(pose["yaw"])
    cy = pose["y"] - lgpr_offset_m * np.sin(pose["yaw"])
    gps_err = lgpr_gps_error(rng, tl, p.lgpr_gps_error_m, p.lgpr_gps_error_tau_s, p.lgpr_gps_error_max_m)
    lgpr_gps = np.column_stack([
        cx + gps_err[:, 0],
        cy + gps_err[:, 1],
        wrap_to_pi(pose["yaw"] + slow_error(rng, tl, p.lgpr_gps_yaw_error_rad, p.lgpr_gps_error_tau_s / 2)),
    ])
    # --- wheel encoders ---------------------------------------------------------------------
    te = np.arange(0.0, T, 1.0 / p.encoder_rate_hz)
    wheels = traj.at(te, ("dist_left", "dist_right"))
    scale = 1.0 + p.encoder_scale_error * rng.standard_normal(2)
    res = p.encoder_resolution_m
    left = np.floor(wheels["dist_left"] * scale[0] / res) * res
    right = np.floor(wheels["dist_right"] * scale[1] / res) * res
    encoder = np.column_stack([te + t0, left, right])
    # --- IMU ----------------------------------------------------------------------------------
    ti = np.arange(0.0, T, 1.0 / p.imu_rate_hz)
    si = traj.at(ti, ("yaw", "roll", "pitch", "v", "a_long", "curvature"))
    a_lat = si["v"] ** 2 * si["curvature"]
    cyw, syw = np.cos(si["yaw"]), np.sin(si["yaw"])
    a_world = np.stack([si["a_long"] * cyw - a_lat * syw, si["a_long"] * syw + a_lat * cyw, np.full_like(ti, GRAVITY)], axis=1)
    rot = Rotation.from_euler("ZYX", np.stack([si["yaw"], si["pitch"], si["roll"]], axis=1))
    accel = rot.inv().apply(a_world) + p.imu_accel_bias * rng.standard_normal(3) + p.imu_accel_noise * rng.standard_normal((ti.size, 3))
    gyro = _body_rates(si["roll"], si["pitch"], si["yaw"], ti) + p.imu_gyro_bias * rng.standard_normal(3) \
        + p.imu_gyro_noise * rng.standard_normal((ti.size, 3))
    imu_yaw = si["yaw"] + slow_error(rng, ti, p.imu_yaw_error_rad, 60.0)
    imu_q = quat_from_rpy(si["roll"], si["pitch"], wrap_to_pi(imu_yaw))
    imu = np.column_stack([ti + t0, accel, gyro, imu_q])
    # --- odometry: dead reckoning relative to the start frame ---------------------------------
    dist = 0.5 * (np.interp(ti, te, left) + np.interp(ti, te, right))
    dt = 1.0 / p.imu_rate_hz
    alpha = dt / p.odom_heading_blend_s
    heading_meas = imu_yaw - imu_yaw[0]
    u = gyro[:, 2] * dt + alpha * np.r_[0.0, heading_meas[:-1]]
    u[0] = 0.0
    yaw_o = lfilter([1.0], [1.0, -(1.0 - alpha)], u)
    dd = np.r_[0.0, np.diff(dist)]
    ox = np.cumsum(dd * np.cos(yaw_o))
    oy = np.cumsum(dd * np.sin(yaw_o))
    odom = np.column_stack([ti + t0, ox, oy, np.zeros_like(ti), quat_from_rpy(np.zeros_like(ti), np.zeros_like(ti), wrap_to_pi(yaw_o))])
    return Recording(tl + t0, pose, lgpr_gps, gps, encoder, imu, odom, float(tg[-1]), traj.length_m)
