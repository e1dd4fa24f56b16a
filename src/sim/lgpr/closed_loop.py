"""The closed-loop LGPR world and its safety driver: the car drives on its own LGPR fixes (thesis 5.5, 5.7.3).

Thesis 5.7.3 ("Driving Mode", Fig. 5-10) scores LGPR while the car drives itself on the fixes:
0.36 m mean cross-track error over all weathers and more than 8 km "not a single unplanned
disengagement". ``LgprClosedLoopWorld`` is that drive in the synthetic world:

- **Reference and route.** The car follows a route's clear map run: the vehicle poses of its LGPR
  frames (``RunReader.ground_truth``), read from the GROUNDED files as a user's map would be
  (``from_dataset``; the pairing of ``localization_in_weather_pairs``: the map run is the first
  clear run of the route, lane and direction of a target run in the wanted weather).
- **Radar.** Every sweep (126 Hz, 5.4.1) is rendered at the car's true pose by the generator's own
  code path: ``RadarModel.render`` on the world's ``Subsurface`` (the manifest's parameters and
  seed) with the target run's weather ``GroundState`` and ``DayCalibration`` (its date), then the
  day's mean removed (.gmr), exactly as ``src.sim.lgpr.dataset.generate_run`` writes a run.
- **Odometry.** Wheel encoders, the IMU with its magnetometer yaw and the LGPR unit's own GPS use
  the generator's error model (``src.sim.lgpr.vehicle.SensorParams``: per-wheel scale error and
  1 cm resolution, gyro bias and noise, a slow magnetometer heading error, the unit's slowly
  wandering GPS error bounded by ``lgpr_gps_error_max_m``), sampled on their own clocks; body roll,
  pitch and heave follow the accelerations and vibration as in ``vehicle.drive`` (first-order lag
  instead of its zero-phase smoothing, which would read the future).
- **Vehicle.** The MapLite kinematic bicycle with steering and throttle lag
  (``src.sim.maplite.vehicle.Vehicle``), stepped from event to event (sensor samples, sweeps)
  with the car's (steering rate, acceleration) command held over each radar period.

The car side is ``src.runtime.lgpr.drive.LgprDrive`` (torch-free): ``run_drive`` alternates
``world.sense()`` -> ``car.step(sweep)`` -> ``SafetyDriver.check`` -> ``world.apply(command)``.

**Safety driver.** A disengagement is counted when the true cross-track deviation of the vehicle
origin from the reference exceeds ``max_cross_track_m`` (1.0 m), or when the car has been moving
(true speed above ``moving_speed_mps``) for more than ``max_no_fix_s`` (2 s) without the localizer
giving a fix. The driver puts the car back on the nearest point of the reference, facing along it
(steering straightened, speed kept), hands it back (``car.reengage()``: localization restarts from
the unit's GPS), and the run goes on. Each disengagement is recorded with where and why. (The
thesis counts disengagements but names no threshold: 1.0 m and 2 s are the benchmark's rule.)

``OracleLocalizer`` gives the true pose as a fix (control-only runs, tests).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from src.geometry.angles import wrap_to_pi
from src.runtime.lgpr.drive import Command, ReferencePath, Sweep
from src.runtime.lgpr.tracking import OK, Fix, TrackerConfig
from src.sim.lgpr.vehicle import SensorParams, VehicleParams as LgprVehicleParams, slow_error, smooth_noise, lgpr_gps_error
from src.sim.maplite.vehicle import Vehicle, VehicleParams


@dataclass(frozen=True)
class ClosedLoopParams:
    start_offset_m: float = 3.0  # ours: start this far along the reference (the map covers the array behind the axle)
    start_speed_mps: float = 0.0  # ours: start at rest (> 0: a rolling start, steering at the path's curvature)
    render_radar: bool = True  # False: sweeps carry no frame (control-only runs with the oracle)
    horizon_s: float = 1800.0  # ours: the slow sensor errors are drawn for this long, then held
    max_step_s: float = 0.005  # ours: the vehicle's largest integration step
    body_lag_s: float = 0.15  # as vehicle.drive: body roll / pitch lag behind the accelerations
    seed: int = 0


@dataclass(frozen=True)
class SafetyParams:
    max_cross_track_m: float = 1.0  # the benchmark's rule (thesis 5.7.3 counts disengagements, names no threshold)
    max_no_fix_s: float = 2.0  # the benchmark's rule: moving this long without a fix
    moving_speed_mps: float = 0.5  # ours: "moving"


@dataclass(frozen=True)
class Disengagement:
    t: float
    x: float
    y: float
    s_m: float  # where along the reference
    reason: str  # 'cross_track' or 'no_fix'
    cross_track_m: float
    no_fix_s: float
    detail: str = ""


class _SensorErrors:
    """The generator's sensor error model (vehicle.record), drawn once per run on fixed clocks."""

    def __init__(self, p: SensorParams, rng: np.random.Generator, horizon_s: float):
        self.p = p
        self.scale = 1.0 + p.encoder_scale_error * rng.standard_normal(2)
        self.gyro_bias = p.imu_gyro_bias * rng.standard_normal(3)[2]
        ti = np.arange(0.0, horizon_s, 1.0 / p.imu_rate_hz)
        self.imu_yaw = slow_error(rng, ti, p.imu_yaw_error_rad, 60.0)
        tl = np.arange(0.0, horizon_s, 1.0 / p.lgpr_rate_hz)
        self.gps_xy = lgpr_gps_error(rng, tl, p.lgpr_gps_error_m, p.lgpr_gps_error_tau_s, p.lgpr_gps_error_max_m)
        self.gps_yaw = slow_error(rng, tl, p.lgpr_gps_yaw_error_rad, p.lgpr_gps_error_tau_s / 2)
        self.rng = rng

    @staticmethod
    def _at(arr, rate, t):
        return arr[min(max(int(round(t * rate)), 0), len(arr) - 1)]

    def imu_yaw_error(self, t):
        return self._at(self.imu_yaw, self.p.imu_rate_hz, t)

    def gps_error(self, t):
        return self._at(self.gps_xy, self.p.lgpr_rate_hz, t), self._at(self.gps_yaw, self.p.lgpr_rate_hz, t)


class OracleLocalizer:
    """A perfect localizer: the world's true pose as the fix of every sweep (control-only runs)."""

    name = "oracle"
    lever_m = (0.0, 0.0)
    tracker_config = TrackerConfig(fusion="ekf")

    def __init__(self, world: LgprClosedLoopWorld):
        self.world = world

    def localize(self, frame, pred) -> Fix:
        x, y, yaw = self.world.true_pose
        return Fix(x, y, yaw, 0.0, 0.0, status=OK, correlation=1.0, overlap=11)


class LgprClosedLoopWorld:
    """See module docstring. Built from parts (tests) or ``from_dataset`` (a GROUNDED root).

    ``subsurface``, ``radar``, ``ground``, ``day``: the generator's objects (may be None with
    ``params.render_radar`` False). ``sensors``, ``lgpr_vehicle``: the generator's SensorParams and
    VehicleParams (body motion, track width); ``vehicle``: the MapLite vehicle's.
    """

    def __init__(self, reference, subsurface=None, radar=None, ground=None, day=None,
                 sensors: SensorParams | None = None, lgpr_vehicle: LgprVehicleParams | None = None,
                 vehicle: VehicleParams | None = None, params: ClosedLoopParams | None = None, t0: float = 0.0):
        self.params = p = params or ClosedLoopParams()
        self.reference = reference if isinstance(reference, ReferencePath) else ReferencePath(reference)
        self.subsurface, self.radar, self.ground, self.day = subsurface, radar, ground, day
        if p.render_radar and any(v is None for v in (subsurface, radar, ground, day)):
            raise ValueError("render_radar needs subsurface, radar, ground and day (or params.render_radar=False)")
        self.sensors = sensors or SensorParams()
        self.body = lgpr_vehicle or LgprVehicleParams()
        self.rng = np.random.default_rng([int(p.seed), 0xC105ED])
        self.errors = _SensorErrors(self.sensors, self.rng, p.horizon_s)
        n_vib = int(p.horizon_s * self.sensors.lgpr_rate_hz) + 1
        sig = self.sensors.lgpr_rate_hz / (2 * np.pi * self.body.body_vibration_hz)
        self._vib = np.stack([self.body.body_vibration_rad * smooth_noise(self.rng, n_vib, sig),
                              self.body.body_vibration_rad * smooth_noise(self.rng, n_vib, sig),
                              self.body.heave_std_m * smooth_noise(self.rng, n_vib, sig)], axis=1)
        self.t0 = float(t0)
        start = self.reference.pose_at(p.start_offset_m)
        self.vehicle = Vehicle(start, vehicle or VehicleParams(), speed=p.start_speed_mps)
        if p.start_speed_mps > 0:  # a rolling start on the path: steering at the reference's curvature
            ref = self.reference
            kappa = float(np.interp(p.start_offset_m, ref.s, np.gradient(ref.heading, ref.s)))
            vp = self.vehicle.p
            self.vehicle.delta = float(np.clip(np.arctan(vp.wheelbase * kappa), -vp.max_steer, vp.max_steer))
        self.t = self.t0
        self._wheels = np.zeros(2)  # true left, right wheel distance
        self._roll = self._pitch = 0.0
        self._k_enc = self._k_imu = 0
        self._k_sweep = 0
        self._enc_rows: list = []
        self._imu_rows: list = []
        self._hint: int | None = None
        self.resets = 0
        self._advance_to(self._sweep_time(0), Command(0.0, 0.0))

    # -- construction from a GROUNDED root -----------------------------------------------------
    @classmethod
    def from_dataset(cls, root, route_id: int, weather: str, target_run_id: int | None = None,
                     params: ClosedLoopParams | None = None, vehicle: VehicleParams | None = None):
        """The closed-loop drive of ``route_id`` in ``weather`` on a generated GROUNDED root: the
        weather's ground state and day are those of a target run of the route in that weather
        (``target_run_id`` or the first), the reference its clear map run (module docstring).
        Attributes ``map_run`` (RunReader), ``target_info``, ``map_frames`` and ``map_poses``
        ((N, 5) x, y, yaw, roll, pitch) come with it, for building the car's map."""
        from src.data.grounded.challenges import localization_in_weather_pairs
        from src.data.grounded.reader import GroundedDataset
        from src.sim.lgpr.calibration import DayCalibration
        from src.sim.lgpr.dataset import WorldParams, load_manifest
        from src.sim.lgpr.radar import RadarModel
        from src.sim.lgpr.subsurface import Subsurface
        from src.sim.lgpr.weather import GroundState

        root = Path(root)
        manifest = load_manifest(root)
        wp = WorldParams.build(**{k: v for k, v in manifest["params"].items() if k != "generator"})
        ds = GroundedDataset(root)
        pairs = [pr for pr in localization_in_weather_pairs(ds.runs, target_weathers=(weather,))
                 if pr.target.route_id == route_id and (target_run_id is None or pr.target.run_id == target_run_id)]
        if not pairs:
            raise ValueError(f"{root}: no {weather} target run with a clear map run on route {route_id}"
                             + (f" (run {target_run_id})" if target_run_id is not None else ""))
        pair = pairs[0]
        truth = manifest["run_truth"][str(pair.target.run_id)]
        ground = GroundState(**truth["ground"])
        radar = RadarModel(wp.radar)
        day = DayCalibration.for_date(pair.target.date, wp.seed, radar.depth, wp.radar.n_channels, wp.calibration)
        map_run = ds.run(pair.maps[0])
        gt = map_run.ground_truth()
        map_poses = np.stack([gt[c] for c in ("x", "y", "yaw", "roll", "pitch")], axis=1).astype(np.float64)
        p = params or ClosedLoopParams()
        world = cls(ReferencePath(map_poses[:, :2]), Subsurface(wp.seed, wp.subsurface), radar, ground, day,
                    wp.sensors, wp.vehicle, vehicle, p, t0=float(gt["timestamp"][0]))
        world.map_run, world.target_info = map_run, pair.target
        world.map_frames = map_run.lgpr_frames(kind="gmr")
        world.map_poses = map_poses
        return world

    # -- truth -----------------------------------------------------------------------------------
    @property
    def true_pose(self) -> np.ndarray:
        return self.vehicle.pose

    @property
    def speed(self) -> float:
        return float(self.vehicle.v)

    def cross_track(self) -> tuple[float, float]:
        """(arc length, signed lateral deviation) of the true vehicle origin from the reference."""
        s, lat, k = self.reference.project(self.vehicle.pose[:2], self._hint)
        self._hint = k
        return s, lat

    # -- the loop ----------------------------------------------------------------------------------
    def _sweep_time(self, k: int) -> float:
        return self.t0 + self.sensors.lgpr_start_delay_s + k / self.sensors.lgpr_rate_hz

    def sense(self) -> Sweep:
        """The sensor data of the current radar period (the sweep at the true pose now)."""
        t = self.t
        x, y, yaw = self.vehicle.pose
        vib = self._vib[min(self._k_sweep, len(self._vib) - 1)]
        roll, pitch, heave = self._roll + vib[0], self._pitch + vib[1], vib[2]
        frame = None
        if self.params.render_radar:
            raw = self.radar.render(self.subsurface, np.array([x]), np.array([y]), np.array([yaw]), np.array([roll]),
                                    np.array([pitch]), self.ground, self.day, self.rng, heave=np.array([heave]))
            frame = self.day.remove_mean(raw)[0]
        off = self.radar.params.offset_behind_axle_m if self.radar is not None else 1.10
        exy, eyaw = self.errors.gps_error(t - self.t0)
        gps = np.array([x - off * np.cos(yaw) + exy[0], y - off * np.sin(yaw) + exy[1], wrap_to_pi(yaw + eyaw)])
        enc = np.array(self._enc_rows).reshape(-1, 3)
        imu = np.array(self._imu_rows).reshape(-1, 3)
        self._enc_rows, self._imu_rows = [], []
        return Sweep(t, frame, gps, enc, imu, float(self.vehicle.delta))

    def apply(self, command: Command) -> None:
        """Hold ``command`` over one radar period: the world moves to the next sweep."""
        self._k_sweep += 1
        self._advance_to(self._sweep_time(self._k_sweep), command)

    def _advance_to(self, t_end: float, cmd: Command) -> None:
        s = self.sensors
        veh, body, lag = self.vehicle, self.body, self.params.body_lag_s
        rate = float(cmd.steer_rate) if np.isfinite(cmd.steer_rate) else 0.0
        acc = float(cmd.accel) if np.isfinite(cmd.accel) else -veh.p.max_brake
        half_track = body.track_width_m / 2.0
        while True:
            t_enc = self.t0 + self._k_enc / s.encoder_rate_hz
            t_imu = self.t0 + self._k_imu / s.imu_rate_hz
            if t_enc <= self.t + 1e-9:
                res = s.encoder_resolution_m
                left, right = np.floor(self._wheels * self.errors.scale / res) * res
                self._enc_rows.append((t_enc, left, right))
                self._k_enc += 1
                continue
            if t_imu <= self.t + 1e-9:
                e = self.errors
                wz = veh.yaw_rate + e.gyro_bias + s.imu_gyro_noise * e.rng.standard_normal()
                yaw = wrap_to_pi(veh.theta + e.imu_yaw_error(t_imu - self.t0))
                self._imu_rows.append((t_imu, wz, yaw))
                self._k_imu += 1
                continue
            if self.t >= t_end - 1e-9:
                break
            t_next = min(t_end, t_enc, t_imu, self.t + self.params.max_step_s)
            dt = t_next - self.t
            th0 = veh.theta
            veh.step(rate, acc, dt)
            dth = float(wrap_to_pi(veh.theta - th0))
            ds = veh.v * dt
            self._wheels += (ds - dth * half_track, ds + dth * half_track)
            a = min(dt / lag, 1.0)
            self._roll += (body.roll_per_lateral_accel * veh.v * veh.yaw_rate - self._roll) * a
            self._pitch += (-body.pitch_per_accel * veh.accel - self._pitch) * a
            self.t = t_next
        self.t = t_end

    def reset_onto_reference(self) -> np.ndarray:
        """The safety driver's correction: the nearest reference point, facing along it, steering
        straight, speed kept. Wheels and IMU record no motion for it (the IMU's yaw jumps)."""
        s, _ = self.cross_track()
        pose = self.reference.pose_at(s)
        veh = self.vehicle
        veh.set_pose(pose)
        veh.delta = veh.steer_rate = 0.0
        veh.yaw_rate = 0.0
        self.resets += 1
        return pose


# ---- the safety driver ----------------------------------------------------------------------------
class SafetyDriver:
    """See module docstring: the disengagement rule and the hand-back."""

    def __init__(self, params: SafetyParams | None = None):
        self.p = params or SafetyParams()
        self.disengagements: list[Disengagement] = []
        self._clock: float | None = None  # start of the current stretch of motion without a fix

    def check(self, world: LgprClosedLoopWorld, fix_ok: bool) -> Disengagement | None:
        """After each sweep: the world's truth and whether the car's localizer gave a fix."""
        p, t = self.p, world.t
        s, lat = world.cross_track()
        moving = world.speed > p.moving_speed_mps
        if fix_ok or not moving:
            self._clock = None
        elif self._clock is None:
            self._clock = t
        no_fix = 0.0 if self._clock is None else t - self._clock
        reason = ""
        if abs(lat) > p.max_cross_track_m:
            reason = "cross_track"
        elif no_fix > p.max_no_fix_s:
            reason = "no_fix"
        if not reason:
            return None
        x, y, _ = world.true_pose
        d = Disengagement(t, float(x), float(y), float(s), reason, float(lat), float(no_fix))
        world.reset_onto_reference()
        self._clock = None
        self.disengagements.append(d)
        return d


# ---- one drive ------------------------------------------------------------------------------------
@dataclass
class DriveLog:
    """Per sweep: time, true and estimated pose, fix, true signed cross-track, speed, mode; and the
    disengagements. ``summary`` gives the numbers of the benchmark's JSON."""

    t: list = field(default_factory=list)
    true: list = field(default_factory=list)
    est: list = field(default_factory=list)
    fix_ok: list = field(default_factory=list)
    cross_track: list = field(default_factory=list)
    s: list = field(default_factory=list)
    speed: list = field(default_factory=list)
    mode: list = field(default_factory=list)
    errors: list = field(default_factory=list)
    loop_s: list = field(default_factory=list)
    disengagements: list = field(default_factory=list)
    distance_m: float = 0.0
    reached_end: bool = False

    def arrays(self) -> dict:
        return {k: np.asarray(getattr(self, k)) for k in ("t", "true", "est", "fix_ok", "cross_track", "s", "speed", "mode")}

    def summary(self, moving_speed_mps: float = 0.5) -> dict:
        a = self.arrays()
        moving = a["speed"] > moving_speed_mps if len(a["t"]) else np.zeros(0, bool)
        err = np.linalg.norm(a["est"][:, :2] - a["true"][:, :2], axis=1) if len(a["t"]) else np.zeros(0)
        ok_err = np.isfinite(err) & moving
        ct = np.abs(a["cross_track"])[moving] if len(a["t"]) else np.zeros(0)
        return {"km": self.distance_m / 1000.0, "disengagements": len(self.disengagements),
                "cross_track_mean_m": float(ct.mean()) if ct.size else float("nan"),
                "cross_track_max_m": float(ct.max()) if ct.size else float("nan"),
                "total_mean_m": float(err[ok_err].mean()) if ok_err.any() else float("nan"),
                "fix_rate": float(np.mean(a["fix_ok"])) if len(a["t"]) else float("nan"),
                "sweeps": len(self.t), "loop_errors": len([e for e in self.errors if e]),
                "loop_ms_median": float(1e3 * np.median(self.loop_s)) if self.loop_s else float("nan"),
                "reached_end": self.reached_end,
                "where": [{"t": d.t, "s_m": d.s_m, "x": d.x, "y": d.y, "reason": d.reason,
                           "cross_track_m": d.cross_track_m} for d in self.disengagements]}


def run_drive(world: LgprClosedLoopWorld, car, safety: SafetyDriver | None = None, max_sweeps: int | None = None,
              max_time_s: float | None = None, stop_at_end: bool = True) -> DriveLog:
    """Drive ``car`` (an ``LgprDrive``) in ``world`` until it has stopped at the reference's end,
    ``max_sweeps`` or ``max_time_s`` (simulated) have passed; the safety driver watches every sweep."""
    safety = safety or SafetyDriver()
    log = DriveLog()
    t_start = world.t
    n = 0
    while (max_sweeps is None or n < max_sweeps) and (max_time_s is None or world.t - t_start < max_time_s):
        sweep = world.sense()
        c0 = time.perf_counter()
        cmd, status = car.step(sweep)
        log.loop_s.append(time.perf_counter() - c0)
        s, lat = world.cross_track()
        log.t.append(world.t)
        log.true.append(world.true_pose)
        log.est.append(np.asarray(status.estimate, dtype=float))
        log.fix_ok.append(bool(status.fix.ok))
        log.cross_track.append(lat)
        log.s.append(s)
        log.speed.append(world.speed)
        log.mode.append(status.mode)
        log.errors.append(status.error)
        d = safety.check(world, status.fix.ok)
        if d is not None:
            log.disengagements.append(d)
            car.reengage()
        x0, y0 = world.vehicle.x, world.vehicle.y
        world.apply(cmd)
        log.distance_m += float(np.hypot(world.vehicle.x - x0, world.vehicle.y - y0))
        n += 1
        if stop_at_end and world.reference.length - s < 2.0 * car.p.end_margin_m and world.speed < 0.05:
            log.reached_end = True
            break
    return log
