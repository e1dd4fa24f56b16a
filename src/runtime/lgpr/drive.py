"""The car-side LGPR driving loop: dual EKF + one localizer + pure pursuit + the speed law (thesis 5.4.3, 5.5).

What a vehicle runs once per radar sweep (``LgprDrive.step``), torch-free:

1. the wheel-encoder and IMU samples since the last sweep go into the dual EKF of 5.4.3
   (``src.runtime.lgpr.fusion``), live: ``LiveOdometry`` turns the encoders' 1 cm distance steps
   into speeds with the same windowed fit as the recorded runs (``Odometry.speeds``);
2. the tracker both localizers feed (``src.runtime.lgpr.tracking``, fusion "ekf") predicts the
   sweep's coarse pose (the EKF's, or the LGPR unit's own GPS when it has no track), the localizer
   (``CorrelationSweep``: the PSO of 5.4.2; ``LgprNetSweep``: LGPRNet through ONNX, 5.6) returns a
   fix or "no fix", and the tracker fuses it;
3. pure pursuit (5.5.1, ``delta = atan(2 L x / d^2)``) on the reference path (the route's map run)
   from the estimate, the speed law of 5.5.2 (``v = min(v_max, alpha v_max / |delta|)``, alpha
   0.1) with a stop at the end of the reference, and the actuator PIDs (5.3.4) give the command:
   a steering rate and an acceleration.

Safety (ours; ARCHITECTURE.md "Errors and safety"): the step never raises. A failing localizer is
"no fix"; any other failure gives a braking command and a status with the reason. The car drives
only on a localized estimate: before the first accepted fix, when the global EKF's health is
'lost' or its position standard deviation passes ``stop_pos_std_m``, it brakes to a stop (mode
"stop"); when the health is 'degraded' or the deviation passes ``slow_pos_std_m`` it drives at
``slow_fraction`` of v_max (mode "slow").
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from src.geometry.angles import wrap_to_pi
from src.geometry.polyline import point_at, project_on_segments
from src.geometry.se2 import to_frame
from src.runtime.control.pid import PID
from src.runtime.control.pure_pursuit import PurePursuit
from src.runtime.control.speed_control import speed_law
from src.runtime.lgpr.fusion import DualEkf, FusionConfig, Odometry
from src.runtime.lgpr.map import ArrayGeometry
from src.runtime.lgpr.tracking import NO_FIX, Fix, Prediction, Tracker, TrackerConfig
from src.utils.config import ConfigError

MPH = 0.44704  # m/s per mph

DRIVE, SLOW, STOP = "drive", "slow", "stop"


@dataclass(frozen=True)
class DriveParams:
    """The car loop's tunables (thesis values where 5.5 gives them)."""

    v_max_mps: float = 15.0 * MPH  # 5.5.2: v_max = 10-20 mph; ours: the middle, 15 mph (6.7 m/s)
    alpha: float = 0.1  # 5.5.2
    wheelbase_m: float = 2.7  # ours: the MapLite vehicle (a Prius), src.sim.maplite.vehicle
    lookahead_m: float = 8.0  # 3.4.1: pure pursuit d = 8 m at speed
    min_lookahead_m: float = 4.0  # ours: d(v) = clip(lookahead_time_s v, min_lookahead_m, lookahead_m), as MapLite
    lookahead_time_s: float = 1.0  # ours
    max_steer_rad: float = 0.55  # ours: the MapLite vehicle's limit
    steer_pid: tuple = (8.0, 0.0, 0.1)  # ours: MapLite's actuator PIDs (StackParams), 5.3.4
    speed_pid: tuple = (1.5, 0.3, 0.0)  # ours
    max_steer_rate: float = 0.8  # ours (rad/s)
    max_accel: float = 1.5  # ours (m/s^2)
    max_brake: float = 4.0  # ours (m/s^2)
    stop_decel_mps2: float = 1.5  # ours: comfortable stop at the end of the reference
    end_margin_m: float = 2.0  # ours: stop this far before the reference's end
    path_ahead_m: float = 30.0  # ours: reference handed to pure pursuit, ahead of the estimate
    path_step_m: float = 0.25  # ours: reference resampling
    slow_pos_std_m: float = 0.3  # ours: global EKF position std beyond which the car slows ...
    stop_pos_std_m: float = 1.0  # ours: ... and stops
    slow_fraction: float = 0.5  # ours: v_max fraction while 'slow'
    sweep_dt_s: float = 1.0 / 126.0  # the radar period (5.4.1: 126 Hz), used for the first step only

    def __post_init__(self):
        for name in ("v_max_mps", "alpha", "wheelbase_m", "lookahead_m", "min_lookahead_m", "max_steer_rad",
                     "max_steer_rate", "max_accel", "max_brake", "stop_decel_mps2", "path_ahead_m", "path_step_m",
                     "slow_pos_std_m", "stop_pos_std_m", "slow_fraction", "sweep_dt_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
                raise ConfigError(f"DriveParams.{name}: {v!r}, expected a finite number > 0")
        if self.stop_pos_std_m < self.slow_pos_std_m:
            raise ConfigError(f"DriveParams: stop_pos_std_m {self.stop_pos_std_m} < slow_pos_std_m {self.slow_pos_std_m}")


# ---- what the car's sensors hand the loop, and what it answers ---------------------------------
@dataclass(frozen=True)
class Sweep:
    """One radar period of sensor data: the LGPR sweep at ``t`` (.gmr (11, 369), or None when the
    unit gave none), the LGPR unit's own GPS fix of the array centre (x, y, yaw; 5.4.2, 6.5.3),
    wheel-encoder rows (t, left, right distance) and IMU rows (t, yaw rate, magnetometer yaw)
    recorded since the previous sweep, and the measured steering angle (rad)."""

    t: float
    frame: np.ndarray | None
    lgpr_gps: np.ndarray
    encoder: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    imu: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    steering_angle: float = 0.0


@dataclass(frozen=True)
class Command:
    """Actuator commands (steering rate rad/s, acceleration m/s^2) and the set-points behind them."""

    steer_rate: float
    accel: float
    steer_target: float = 0.0
    speed_target: float = 0.0


@dataclass(frozen=True)
class DriveStatus:
    t: float
    mode: str  # drive / slow / stop
    reason: str = ""  # why slow or stop ('' when driving)
    estimate: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    fix: Fix = field(default_factory=Fix)
    source: str = ""  # the prediction's source: 'track' or 'gps'
    health: str = ""
    health_reason: str = ""
    position_std_m: float = float("nan")
    progress_m: float = float("nan")  # arc length of the estimate along the reference
    cross_track_m: float = float("nan")  # estimated lateral offset from the reference (+ left)
    remaining_m: float = float("nan")
    speed_mps: float = float("nan")  # measured (encoders)
    error: str = ""  # a caught failure of the loop itself

    @property
    def fix_ok(self) -> bool:
        return self.fix.ok


# ---- the reference path -------------------------------------------------------------------------
class ReferencePath:
    """A path to follow (e.g. the map run's vehicle poses), resampled every ``step_m``.

    ``project`` gives a point's arc length and signed lateral offset (+ left of the path); near a
    ``hint`` index it searches only ``window_m`` around it (a route may pass itself farther away),
    falling back to the whole path when the point is far from that window.
    """

    def __init__(self, xy, step_m: float = 0.25):
        p = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        if len(p) < 2 or not np.all(np.isfinite(p)):
            raise ValueError(f"reference path: {len(p)} points (or non-finite); expected >= 2 finite (x, y)")
        seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
        p = p[np.r_[True, seg > 1e-9]]
        s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))]
        if s[-1] < step_m:
            raise ValueError(f"reference path: {s[-1]:.3f} m long, shorter than its step {step_m} m")
        su = np.r_[np.arange(0.0, s[-1], step_m), s[-1]]
        self.xy = point_at(p, s, su)
        self.s = su
        d = np.gradient(self.xy, self.s, axis=0)
        self.heading = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
        self.step_m = float(step_m)

    @property
    def length(self) -> float:
        return float(self.s[-1])

    def pose_at(self, s: float) -> np.ndarray:
        s = float(np.clip(s, 0.0, self.length))
        x, y = point_at(self.xy, self.s, s)
        return np.array([x, y, float(wrap_to_pi(np.interp(s, self.s, self.heading)))])

    def project(self, point, hint: int | None = None, window_m: float = 30.0) -> tuple[float, float, int]:
        """(arc length, signed lateral offset, segment index) of the nearest point of the path.
        Beyond either end the lateral offset is measured from the end segment's line."""
        q = np.asarray(point, dtype=np.float64)[:2]
        n = len(self.xy) - 1
        lo, hi = 0, n
        if hint is not None:
            w = int(window_m / self.step_m) + 1
            lo, hi = max(0, hint - w), min(n, hint + w)
        k, t, d = self._nearest(q, lo, hi)
        if hint is not None and d > 0.5 * window_m:
            k, t, d = self._nearest(q, 0, n)
        a, b = self.xy[k], self.xy[k + 1]
        ab = b - a
        length = max(float(np.hypot(*ab)), 1e-12)
        cross = float(ab[0] * (q[1] - a[1]) - ab[1] * (q[0] - a[0])) / length
        if (k == 0 and t <= 0.0) or (k == n - 1 and t >= 1.0):
            lateral = cross  # past an end: the perpendicular distance to the end segment's line
        else:
            lateral = float(np.copysign(d, cross))
        return float(self.s[k] + t * length), lateral, int(k)

    def _nearest(self, q, lo, hi):
        t, d, _, _ = project_on_segments(q, self.xy[lo:hi], self.xy[lo + 1:hi + 1])
        j = int(np.argmin(d))
        return lo + j, float(t[j]), float(d[j])

    def ahead(self, pose, k: int, ahead_m: float, behind_m: float = 1.0) -> np.ndarray:
        """The path from ``behind_m`` before segment ``k`` to ``ahead_m`` after it, in the frame of ``pose``."""
        a = max(0, k - int(behind_m / self.step_m))
        b = min(len(self.xy), k + int(ahead_m / self.step_m) + 2)
        return to_frame(np.asarray(pose, dtype=np.float64), self.xy[a:b])


# ---- live odometry into the dual EKF ------------------------------------------------------------
class LiveOdometry:
    """Wheel-encoder and IMU samples as they arrive -> the dual EKF's measurements (5.4.3).

    Speeds come from ``Odometry.speeds`` on the newest samples (the same windowed fit as a
    recorded run); ``measurements`` are in ``Odometry.measurements``'s form."""

    def __init__(self, speed_window_s: float, keep: int = 400):
        self.window = float(speed_window_s)
        self.keep = int(keep)
        self._enc = np.zeros((0, 2))  # (t, mean wheel distance)
        self._imu = np.zeros((0, 3))  # (t, yaw rate, yaw)
        self._last_speed_t = -np.inf
        self.speed = float("nan")
        self.speed_t = float("nan")

    def add(self, encoder, imu) -> list:
        """New samples -> the new measurements, time-ordered (t, 'speed' | 'imu', values)."""
        out = []
        enc = np.asarray(encoder, dtype=np.float64).reshape(-1, 3)
        if len(enc):
            rows = np.column_stack([enc[:, 0], 0.5 * (enc[:, 1] + enc[:, 2])])
            self._enc = np.vstack([self._enc, rows])[-self.keep:]
            tail = self._enc[-(len(rows) + int(self.window * 200) + 8):]
            ts, vs = Odometry(tail[:, 0], tail[:, 1], np.zeros(0), np.zeros(0), np.zeros(0)).speeds(self.window)
            new = ts > self._last_speed_t
            for ti, v in zip(ts[new], vs[new]):
                out.append((float(ti), "speed", (float(v),)))
            if new.any():
                self._last_speed_t = float(ts[new][-1])
                self.speed, self.speed_t = float(vs[new][-1]), float(ts[new][-1])
        rows = np.asarray(imu, dtype=np.float64).reshape(-1, 3)
        if len(rows):
            self._imu = np.vstack([self._imu, rows])[-self.keep:]
            out += [(float(t), "imu", (float(w), float(y))) for t, w, y in rows]
        out.sort(key=lambda m: m[0])
        return out

    def odometry(self) -> Odometry | None:
        """The buffered samples as an ``Odometry`` (to start a dual EKF), None without any."""
        if not len(self._enc) and not len(self._imu):
            return None
        return Odometry(self._enc[:, 0], self._enc[:, 1], self._imu[:, 0], self._imu[:, 1], self._imu[:, 2])


# ---- the localizers, one interface ----------------------------------------------------------------
class CorrelationSweep:
    """The correlation PSO of 5.4.2 (``CorrelationLocalizer``) per sweep, as ``localize_run`` drives
    it: tracking levels around a track prediction, GPS levels around the unit's GPS."""

    name = "correlation"

    def __init__(self, localizer, run_config=None):
        from src.runtime.lgpr.correlation import RunConfig

        self.localizer = localizer
        self.run_config = run_config or RunConfig()
        g = localizer.map.geometry
        self.lever_m = (g.lever_x_m, g.lever_y_m)
        self.tracker_config = replace(self.run_config, fusion="ekf")

    def localize(self, frame, pred: Prediction) -> Fix:
        levels = self.run_config.track_levels if pred.source == "track" else self.run_config.gps_levels
        return self.localizer.localize(frame, pred.pose, list(levels))


class LgprNetSweep:
    """LGPRNet through ONNX (5.6, ``LGPRNetLocalizer``) per sweep, as its ``localize_run`` drives
    it: one window (times its phases) at the prediction, ``acquire_m`` search when searching."""

    name = "lgprnet"

    def __init__(self, localizer, run_config=None):
        from src.runtime.lgpr.lgprnet_localizer import LGPRNetRunConfig

        self.localizer = localizer
        self.run_config = run_config or LGPRNetRunConfig()
        self.lever_m = (0.0, 0.0)
        self.tracker_config = replace(self.run_config, fusion="ekf")

    def localize(self, frame, pred: Prediction) -> Fix:
        return self.localizer.localize(frame, pred.pose, search_m=self.run_config.acquire_m if pred.searching else 0.0)


# ---- the loop -------------------------------------------------------------------------------------
class LgprDrive:
    """See module docstring. ``reference_xy``: (N, 2) path of the vehicle origin (UTM) to follow;
    ``localizer``: a ``CorrelationSweep``, ``LgprNetSweep`` or any object with ``localize(frame,
    prediction) -> Fix``, ``lever_m`` and ``tracker_config`` (a TrackerConfig with fusion 'ekf')."""

    def __init__(self, reference_xy, localizer, params: DriveParams | None = None,
                 fusion: FusionConfig | None = None, array: ArrayGeometry | None = None):
        self.p = p = params or DriveParams()
        self.localizer = localizer
        cfg = getattr(localizer, "tracker_config", None) or TrackerConfig(fusion="ekf")
        if fusion is not None:
            cfg = replace(cfg, ekf=fusion)
        self.tracker_config: TrackerConfig = replace(cfg, fusion="ekf")
        self.lever_m = tuple(getattr(localizer, "lever_m", (0.0, 0.0)))
        self.array = array or ArrayGeometry()
        self.reference = reference_xy if isinstance(reference_xy, ReferencePath) else ReferencePath(reference_xy, p.path_step_m)
        self.pursuit = PurePursuit(p.wheelbase_m, p.lookahead_m, p.max_steer_rad, p.min_lookahead_m, p.lookahead_time_s)
        self.steer_pid = PID(*p.steer_pid, u_min=-p.max_steer_rate, u_max=p.max_steer_rate)
        self.speed_pid = PID(*p.speed_pid, u_min=-p.max_brake, u_max=p.max_accel)
        self.odometry = LiveOdometry(self.tracker_config.ekf.speed_window_s)
        self.tracker: Tracker | None = None
        self._localized = False
        self._k: int | None = None
        self._t_last: float | None = None

    def reengage(self) -> None:
        """Start localization afresh (after a safety driver handed the car back): the next sweep
        acquires from the LGPR unit's GPS, with a new dual EKF on the buffered odometry."""
        self.tracker = None
        self._localized = False
        self._k = None
        self.steer_pid.reset()
        self.speed_pid.reset()

    def step(self, sweep: Sweep) -> tuple[Command, DriveStatus]:
        """One radar period: never raises (a failure is a braking command and a status saying why)."""
        try:
            return self._step(sweep)
        except Exception as exc:  # noqa: BLE001 - the control loop reports, never raises
            t = float(getattr(sweep, "t", np.nan))
            return (Command(0.0, -self.p.max_brake),
                    DriveStatus(t, STOP, "loop failure", error=f"{type(exc).__name__}: {exc}"))

    # -- internals --------------------------------------------------------------------------------
    def _start_tracker(self) -> bool:
        odo = self.odometry.odometry()
        if odo is None:
            return False
        try:
            tracker = Tracker(self.tracker_config, self.lever_m, odo)
            tracker.ekf = DualEkf(self.tracker_config.ekf, odo)   # live: grows by DualEkf.extend
        except ValueError:
            return False  # no usable odometry yet
        self.tracker = tracker
        return True

    def _step(self, sweep: Sweep):
        p = self.p
        t = float(sweep.t)
        dt = p.sweep_dt_s if self._t_last is None or not np.isfinite(t - self._t_last) or t <= self._t_last else t - self._t_last
        self._t_last = t if np.isfinite(t) else self._t_last
        new = self.odometry.add(sweep.encoder, sweep.imu)
        if self.tracker is None:
            if not self._start_tracker():
                return self._brake(sweep, dt, "waiting for odometry")
        else:
            self.tracker.ekf.extend(new)
        v_meas = self.odometry.speed if np.isfinite(self.odometry.speed) else 0.0
        gps = np.asarray(sweep.lgpr_gps, dtype=np.float64).reshape(-1)
        gps_pose = (np.array([*self.array.vehicle_from_array(gps[0], gps[1], gps[2]), gps[2]])
                    if gps.size >= 3 else np.full(3, np.nan))
        pred = self.tracker.predict(t, gps_pose)
        try:  # a missing sweep (None) is the localizer's "no fix" too
            fix = self.localizer.localize(sweep.frame, pred)
        except Exception as exc:  # noqa: BLE001 - a failing localizer is "no fix"
            fix = Fix(status=NO_FIX, reason=f"localizer failed: {type(exc).__name__}: {exc}")
        if not isinstance(fix, Fix):
            fix = Fix(status=NO_FIX, reason=f"localizer returned {type(fix).__name__}, not a Fix")
        fix, est = self.tracker.update(fix)
        self._localized = self._localized or fix.ok
        if self._localized:
            # the car drives on the global EKF (odometry between fixes), also while the tracker's
            # localizer prior has fallen back to the unit's GPS
            est = self.tracker.ekf.predict(t)
        health = self.tracker.ekf.health(t)
        std = self.tracker.ekf.glob.position_std
        est = np.asarray(est, dtype=np.float64)
        base = dict(t=t, estimate=est, fix=fix, source=pred.source, health=health.state, health_reason=health.reason,
                    position_std_m=std, speed_mps=v_meas)
        mode, reason, v_cap = DRIVE, "", p.v_max_mps
        if not self._localized:
            mode, reason = STOP, "not localized" + (f" ({pred.reason})" if pred.reason else "")
        elif not np.all(np.isfinite(est)):
            mode, reason = STOP, "estimate not finite"
        elif health.lost:
            mode, reason = STOP, f"EKF lost: {health.reason}"
        elif std > p.stop_pos_std_m:
            mode, reason = STOP, f"position std {std:.2f} m > {p.stop_pos_std_m} m"
        elif not health.ok:
            mode, reason, v_cap = SLOW, f"EKF degraded: {health.reason}", p.slow_fraction * p.v_max_mps
        elif std > p.slow_pos_std_m:
            mode, reason, v_cap = SLOW, f"position std {std:.2f} m > {p.slow_pos_std_m} m", p.slow_fraction * p.v_max_mps
        if not np.all(np.isfinite(est)):
            return self._brake(sweep, dt, reason, **{k: v for k, v in base.items() if k != "t"})
        s, lateral, k = self.reference.project(est[:2], self._k)
        self._k = k
        remaining = self.reference.length - s
        local = self.reference.ahead(est, k, p.path_ahead_m)
        self.pursuit.set_speed(v_meas)
        delta = self.pursuit.command(local)
        if delta is None:
            return self._brake(sweep, dt, "no path ahead", **{k2: v for k2, v in base.items() if k2 != "t"})
        v_target = 0.0 if mode == STOP else speed_law(delta, v_cap, p.alpha)
        v_target = min(v_target, float(np.sqrt(2.0 * p.stop_decel_mps2 * max(remaining - p.end_margin_m, 0.0))))
        steer_rate = self.steer_pid.step(delta, float(sweep.steering_angle), dt)
        accel = self.speed_pid.step(v_target, v_meas, dt)
        if v_target < 0.05:
            accel = -p.max_brake if v_meas > 0.05 else min(accel, 0.0)
        status = DriveStatus(mode=mode, reason=reason, progress_m=s, cross_track_m=lateral, remaining_m=remaining, **base)
        return Command(float(steer_rate), float(accel), float(delta), float(v_target)), status

    def _brake(self, sweep: Sweep, dt: float, reason: str, **status):
        v = self.odometry.speed if np.isfinite(self.odometry.speed) else 0.0
        accel = -self.p.max_brake if v > 0.05 else 0.0
        return Command(0.0, accel), DriveStatus(t=float(sweep.t), mode=STOP, reason=reason, **status)
