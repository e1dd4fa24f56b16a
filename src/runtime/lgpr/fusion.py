"""The dual EKF of thesis 5.4.3 behind the LGPR localizers: odometry in both, LGPR fixes in one.

"One instance fuses the wheel encoders and IMU sensor measurements to obtain a filtered odometry
estimate, and a second instance fuses these with the LGPR measurements to obtain an estimate in
the LGPR-GPS reference frame" (5.4.3). ``DualEkf`` holds the two 8-state filters of
``src.runtime.ekf``: ``local`` (``make_local_ekf``: smooth, drifting, never jumps) and ``glob``
(``make_global_ekf``: the same odometry plus the LGPR fixes; may jump when a fix arrives after a
pause). Both take the sensors as 5.4.3 does: the wheel encoders measure only the forward speed
x_dot, the IMU the yaw rate theta_dot and, through its magnetometer, the absolute yaw theta; an
LGPR fix measures (x, y, theta) in UTM. H is a row selection (the EKF's measurement model).

``Odometry`` is what the car's proprioceptive sensors recorded over a run (GROUNDED
``odom/encoder.csv`` and ``odom/imu.csv``, thesis 6.4.2). The encoders log total wheel distance
in 1 cm steps, so a speed comes from the samples of the last ``speed_window_s`` (``speeds``); a
measurement enters the filters at the time of its newest sample (``advance``): nothing reads the
future.

Beyond the thesis (ours): the global filter's Mahalanobis gate rejects fixes far from its
prediction (a false correlation peak); when the localizer acquires its track from the GPS prior
(at the start, or after the tracker declared it lost) the fix sets the global position ungated.
A fix with a non-finite or out-of-range value is refused (``fuse`` returns False) and changes
nothing; odometry samples with non-finite values are refused by the filters themselves
(src.runtime.ekf). ``health(t)`` is the global filter's health, which the tracker acts on.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from src.geometry.rotations import yaw_from_quat
from src.runtime.ekf import OMEGA, STATE_BOUND, THESIS_PROCESS_NOISE, THETA, VX, X, Health, make_global_ekf, make_local_ekf
from src.utils.config import ConfigError


@dataclass(frozen=True)
class FusionConfig:
    """Measurement noise of the dual EKF (thesis 5.4.3 gives only the process noise)."""

    process_noise: tuple = THESIS_PROCESS_NOISE  # 5.4.3 diag(w)
    fix_std_m: float = 0.05  # ours: an LGPR fix's position, per axis
    fix_yaw_std_rad: float = 0.1  # ours: an LGPR fix's yaw; one correlation sweep sees yaw to ~2 deg, the IMU's is better
    wheel_speed_std_mps: float = 0.2  # ours: loose, the encoders' scale error (0.4 % a wheel) is a bias the filter lacks
    speed_window_s: float = 0.2  # ours: encoder samples per speed (1 cm distance steps)
    yaw_rate_std_rps: float = 0.005  # ours: gyro noise and bias
    imu_yaw_std_rad: float | None = 0.01  # ours: magnetometer yaw (5.4.3); None: the IMU gives no yaw
    gate_probability: float = 0.9999  # chi-square quantile of both filters' Mahalanobis gate

    def __post_init__(self):
        for name in ("fix_std_m", "fix_yaw_std_rad", "wheel_speed_std_mps", "speed_window_s", "yaw_rate_std_rps"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
                raise ConfigError(f"FusionConfig.{name}: {v!r}, expected a finite number > 0")
        if self.imu_yaw_std_rad is not None and not (isinstance(self.imu_yaw_std_rad, (int, float))
                                                     and np.isfinite(self.imu_yaw_std_rad) and self.imu_yaw_std_rad > 0):
            raise ConfigError(f"FusionConfig.imu_yaw_std_rad: {self.imu_yaw_std_rad!r}, expected a finite number > 0 or None")
        if not (isinstance(self.gate_probability, (int, float)) and 0 < self.gate_probability <= 1):
            raise ConfigError(f"FusionConfig.gate_probability: {self.gate_probability!r}, expected a probability in (0, 1]")


@dataclass(frozen=True)
class Odometry:
    """Wheel encoders and IMU of one run: (K,) encoder times and mean wheel distance (m), (L,) IMU
    times, yaw rates (rad/s) and yaws (rad; NaN where the IMU logs no orientation)."""

    t_encoder: np.ndarray
    distance: np.ndarray
    t_imu: np.ndarray
    yaw_rate: np.ndarray
    yaw: np.ndarray

    @classmethod
    def from_run(cls, run) -> Odometry:
        """From a GROUNDED ``RunReader`` (src.data.grounded.reader); its streams are all on the GPS
        clock, as the LGPR frames (the layout's synchronised timestamps, thesis 6.5.3)."""
        enc, imu = run.encoder(), run.imu()
        q = np.stack([imu[c] for c in ("qx", "qy", "qz", "qw")], axis=1)
        logged = np.linalg.norm(q, axis=1) > 0.5  # IMUs without an orientation estimate log zeros
        yaw = np.where(logged, yaw_from_quat(np.where(logged[:, None], q, [0.0, 0.0, 0.0, 1.0])), np.nan)
        return cls(np.asarray(enc["timestamp"], dtype=float),
                   0.5 * (np.asarray(enc["left_distance"], dtype=float) + np.asarray(enc["right_distance"], dtype=float)),
                   np.asarray(imu["timestamp"], dtype=float), np.asarray(imu["wz"], dtype=float), yaw)

    def speeds(self, window_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Forward speed at each encoder sample from the samples of the ``window_s`` before it:
        the slope at the newest sample of a least-squares parabola through the mean wheel
        distance (no lag under constant acceleration; a straight line through the window would
        give the speed of its middle). Returns (times, speeds) from the first full window on; windows
        without a usable speed (see below, or non-finite distances) are left out."""
        t, d = self.t_encoder, self.distance
        dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
        n = int(round(window_s / dt)) + 1 if dt > 0 else 0
        if n < 3 or t.size < n:
            return np.zeros(0), np.zeros(0)
        win = np.lib.stride_tricks.sliding_window_view
        tau = win(t, n) - t[n - 1:, None]  # (K, n), <= 0
        dd = win(d, n) - d[n - 1:, None]
        # ours: a window across a clock jump or a gap longer than 2 windows, with a non-finite or a
        # backward time, or with fewer than 3 distinct times (no parabola) gives no speed
        steps = np.diff(tau, axis=1)
        ok = (np.all(np.isfinite(tau), axis=1) & np.all(steps >= 0, axis=1) & (np.sum(steps > 0, axis=1) >= 2)
              & (-tau[:, 0] <= 2 * window_s))
        a = np.stack([np.ones_like(tau[ok]), tau[ok], tau[ok] ** 2], axis=-1)  # d = c0 + c1 tau + c2 tau^2
        v = np.full(tau.shape[0], np.nan)
        if ok.any():
            coef = np.linalg.solve(np.einsum("kni,knj->kij", a, a), np.einsum("kni,kn->ki", a, dd[ok])[..., None])
            v[ok] = coef[:, 1, 0]
        keep = np.isfinite(v)
        return t[n - 1:][keep], v[keep]

    def measurements(self, speed_window_s: float) -> list:
        """Time-ordered (t, kind, values): 'speed' (x_dot,) and 'imu' (theta_dot, theta)."""
        out = [(ti, "speed", (v,)) for ti, v in zip(*self.speeds(speed_window_s))]
        out += [(ti, "imu", (w, y)) for ti, w, y in zip(self.t_imu, self.yaw_rate, self.yaw)]
        out.sort(key=lambda m: m[0])
        return out


class DualEkf:
    """The local and global EKF of 5.4.3, fed by one run's odometry; the global one takes fixes."""

    def __init__(self, cfg: FusionConfig, odometry: Odometry):
        self.cfg = cfg
        self._meas = odometry.measurements(cfg.speed_window_s)
        if not self._meas:
            raise ValueError("odometry: no wheel-encoder or IMU measurements; the dual EKF (5.4.3) needs them")
        # start at the first speed, yaw rate and yaw recorded (a run may start rolling)
        first = {kind: v for _, kind, v in reversed(self._meas[:200])}
        x0 = np.zeros(8)
        x0[VX] = first.get("speed", (0.0,))[0]
        w, yaw = first.get("imu", (0.0, np.nan))
        x0[OMEGA], x0[THETA] = w, (yaw if np.isfinite(yaw) else 0.0)
        kw = {"x0": x0, "t0": self._meas[0][0], "process_noise": cfg.process_noise,
              "gate_probability": cfg.gate_probability}
        self.local, self.glob = make_local_ekf(**kw), make_global_ekf(**kw)
        self._next = 0

    def extend(self, measurements: list) -> None:
        """Append live odometry measurements ``(t, kind, value)`` (a car's loop; a recorded run
        gives them all at construction). Those already fused are dropped from the buffer."""
        if self._next:
            del self._meas[:self._next]
            self._next = 0
        self._meas.extend(measurements)

    def advance(self, t: float) -> None:
        """Feed both filters every odometry measurement recorded by time ``t``."""
        c = self.cfg
        while self._next < len(self._meas) and self._meas[self._next][0] <= t:
            stamp, kind, v = self._meas[self._next]
            self._next += 1
            for f in (self.local, self.glob):
                if kind == "speed":
                    f.update_wheel_speed(stamp, v[0], c.wheel_speed_std_mps ** 2)
                elif c.imu_yaw_std_rad is None or not np.isfinite(v[1]):
                    f.update_imu(stamp, v[0], c.yaw_rate_std_rps ** 2)
                else:
                    f.update_imu(stamp, v[0], c.yaw_rate_std_rps ** 2, v[1], c.imu_yaw_std_rad ** 2)

    def predict(self, t: float) -> np.ndarray:
        """Global (x, y, yaw) at ``t`` from the odometry recorded by then."""
        self.advance(t)
        self.glob.predict_to(t)
        return self.glob.pose

    def fuse(self, t: float, x: float, y: float, yaw: float, acquire: bool = False) -> bool:
        """An LGPR fix into the global filter; False when its gate rejects it. ``acquire``: the
        localizer (re-)acquired its track from the GPS prior, so the fix sets the position."""
        if not (np.all(np.isfinite([t, x, y, yaw])) and abs(x) <= STATE_BOUND[X] and abs(y) <= STATE_BOUND[X]):
            return False
        self.advance(t)
        c = self.cfg
        if acquire:
            if not self.glob.predict_to(t) or not self.glob.reset_position(x, y, c.fix_std_m ** 2):
                return False
            self.glob.update(t, [yaw], [THETA], [c.fix_yaw_std_rad ** 2], "pose_fix")
            return True
        return self.glob.update_pose_fix(t, x, y, yaw, c.fix_std_m ** 2, c.fix_yaw_std_rad ** 2)

    def health(self, t: float | None = None) -> Health:
        """The global filter's health at ``t`` (src.runtime.ekf: ok / degraded / lost and why)."""
        return self.glob.health_at(t)
