"""8-state EKF of thesis 5.4.3 (the robot_localization architecture of its ref. [89]).

State x = [x, y, theta, vx, vy, omega, ax, ay] with velocities and accelerations in the body
frame (REP-103: x forward, y left). Prediction is the omnidirectional constant-acceleration model

    x'     = x + (vx c - vy s) dt + 1/2 (ax c - ay s) dt^2        c = cos theta, s = sin theta
    y'     = y + (vx s + vy c) dt + 1/2 (ax s + ay c) dt^2
    theta' = theta + omega dt
    vx'    = vx + ax dt,   vy' = vy + ay dt,   omega, ax, ay constant

with process noise Q = diag(w) dt, diag(w) = [0.5, 0.5, 6, 2.5, 2.5, 2, 1, 1] x 1e-2 (5.4.3).
Every sensor measures state variables directly, so H is a row selection (5.4.3: "all 0's except
for 1's in the diagonal positions of the measured state variables"); a measurement names the
indices it observes. Two instances (5.4.3): ``make_local_ekf`` (wheel encoders + IMU: smooth,
drifting) and ``make_global_ekf`` (the same plus absolute pose fixes, may jump).

Beyond the thesis: Mahalanobis gating (innovations with d^2 above the chi-square quantile are
rejected and counted; after ``max_consecutive_gated`` rejections in a row of one sensor its next
value is accepted, so a state that went wrong cannot lock the sensor out for good), and out-of-order measurements: the filter keeps a short history of
(time, state, covariance) and the measurements applied since; a measurement older than the
filter time rewinds to the snapshot before it and replays the rest. Measurements older than the
history are dropped and counted (``stats['too_late']``).
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field

import numpy as np
from scipy.stats import chi2

from src.geometry.angles import wrap_to_pi

X, Y, THETA, VX, VY, OMEGA, AX, AY = range(8)
ANGLE_STATES = (THETA,)
THESIS_PROCESS_NOISE = (0.5e-2, 0.5e-2, 6e-2, 2.5e-2, 2.5e-2, 2e-2, 1e-2, 1e-2)   # 5.4.3 diag(w)


@dataclass(order=True)
class Measurement:
    t: float
    seq: int
    z: np.ndarray = field(compare=False)
    idx: tuple = field(compare=False)
    R: np.ndarray = field(compare=False)
    name: str = field(compare=False, default="")


class EKF:
    """The 8-state filter. ``predict_to(t)`` then ``update(...)``, or just ``update`` with a time."""

    def __init__(self, process_noise=THESIS_PROCESS_NOISE, x0=None, P0=None, t0: float = 0.0,
                 gate_probability: float = 0.9999, history_s: float = 1.0, max_dt: float = 0.1,
                 max_consecutive_gated: int = 10):
        q = np.asarray(process_noise, dtype=float)
        if q.shape != (8,) or np.any(q < 0) or not np.all(np.isfinite(q)):
            raise ValueError(f"process_noise: {q.tolist()}, expected 8 finite non-negative values (5.4.3 diag(w))")
        self.q = q
        self.x = np.zeros(8) if x0 is None else np.asarray(x0, dtype=float).copy()
        self.P = np.eye(8) * 1e-3 if P0 is None else np.asarray(P0, dtype=float).copy()
        self.t = float(t0)
        self.gate_probability = gate_probability
        self.history_s = history_s
        self.max_dt = max_dt          # long gaps are integrated in sub-steps of at most this
        self._gates: dict[int, float] = {}
        self.max_consecutive_gated = max_consecutive_gated
        self._gated_run: dict[str, int] = {}
        self._seq = 0
        self._history: list[tuple[float, np.ndarray, np.ndarray]] = [(self.t, self.x.copy(), self.P.copy())]
        self._applied: list[Measurement] = []
        self.stats = {"accepted": 0, "gated": 0, "forced": 0, "too_late": 0, "replayed": 0, "invalid": 0}

    # ---- process model ------------------------------------------------------------------
    @staticmethod
    def transition(x: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """f(x, dt) and its Jacobian F."""
        th, vx, vy, ax, ay = x[THETA], x[VX], x[VY], x[AX], x[AY]
        c, s = np.cos(th), np.sin(th)
        h = 0.5 * dt * dt
        xn = x.copy()
        xn[X] += (vx * c - vy * s) * dt + (ax * c - ay * s) * h
        xn[Y] += (vx * s + vy * c) * dt + (ax * s + ay * c) * h
        xn[THETA] = wrap_to_pi(th + x[OMEGA] * dt)
        xn[VX] += ax * dt
        xn[VY] += ay * dt
        F = np.eye(8)
        F[X, THETA] = (-vx * s - vy * c) * dt + (-ax * s - ay * c) * h
        F[X, VX], F[X, VY], F[X, AX], F[X, AY] = c * dt, -s * dt, c * h, -s * h
        F[Y, THETA] = (vx * c - vy * s) * dt + (ax * c - ay * s) * h
        F[Y, VX], F[Y, VY], F[Y, AX], F[Y, AY] = s * dt, c * dt, s * h, c * h
        F[THETA, OMEGA] = dt
        F[VX, AX] = dt
        F[VY, AY] = dt
        return xn, F

    def _predict(self, dt: float) -> None:
        while dt > 1e-12:
            step = min(dt, self.max_dt)
            self.x, F = self.transition(self.x, step)
            self.P = F @ self.P @ F.T
            self.P[np.diag_indices(8)] += self.q * step
            dt -= step

    def predict_to(self, t: float) -> None:
        """Advance the state to time ``t`` (no-op for t <= current time)."""
        if t > self.t:
            self._predict(t - self.t)
            self.t = float(t)

    # ---- measurement update -------------------------------------------------------------
    def _gate(self, m: int) -> float:
        if m not in self._gates:
            self._gates[m] = float(chi2.ppf(self.gate_probability, m)) if self.gate_probability < 1 else np.inf
        return self._gates[m]

    def _correct(self, meas: Measurement) -> bool:
        idx = list(meas.idx)
        y = meas.z - self.x[idx]
        for k, i in enumerate(idx):
            if i in ANGLE_STATES:
                y[k] = wrap_to_pi(y[k])
        Ph = self.P[:, idx]
        S = Ph[idx, :] + meas.R
        try:
            Sinv = np.linalg.inv(S)
        except np.linalg.LinAlgError:
            self.stats["invalid"] += 1
            return False
        if float(y @ Sinv @ y) > self._gate(len(idx)):
            run = self._gated_run.get(meas.name, 0) + 1
            self._gated_run[meas.name] = run
            if run <= self.max_consecutive_gated:
                self.stats["gated"] += 1
                return False
            # the sensor disagrees for too long: the state, not the sensor, is wrong (lock-out)
            self.stats["forced"] += 1
        self._gated_run[meas.name] = 0
        K = Ph @ Sinv
        self.x = self.x + K @ y
        self.x[THETA] = wrap_to_pi(self.x[THETA])
        # Joseph form keeps P symmetric positive definite
        IKH = np.eye(8)
        IKH[:, idx] -= K
        self.P = IKH @ self.P @ IKH.T + K @ meas.R @ K.T
        self.stats["accepted"] += 1
        return True

    def update(self, t: float, z, idx, R, name: str = "") -> bool:
        """Fuse measurement ``z`` of states ``idx`` with covariance ``R`` taken at time ``t``.

        Returns True when accepted. Non-finite input and gated outliers return False; nothing raises
        for bad sensor values (they are counted in ``stats``), only for wrong shapes.
        """
        z = np.atleast_1d(np.asarray(z, dtype=float))
        idx = tuple(int(i) for i in np.atleast_1d(idx))
        R = np.asarray(R, dtype=float)
        R = np.diag(np.atleast_1d(R)) if R.ndim <= 1 else R
        if z.shape != (len(idx),) or R.shape != (len(idx), len(idx)) or not all(0 <= i < 8 for i in idx):
            raise ValueError(f"EKF.update({name or 'measurement'}): z {z.shape}, idx {idx}, R {R.shape}; "
                             "expected z (m,), m state indices in 0..7, R (m,) or (m, m)")
        if not (np.all(np.isfinite(z)) and np.all(np.isfinite(R)) and np.isfinite(t)):
            self.stats["invalid"] += 1
            return False
        self._seq += 1
        meas = Measurement(float(t), self._seq, z, idx, R, name)
        if t >= self.t:
            self.predict_to(t)
            ok = self._correct(meas)
            self._remember(meas)
            return ok
        return self._insert_late(meas)

    def _remember(self, meas: Measurement) -> None:
        self._applied.append(meas)
        self._history.append((self.t, self.x.copy(), self.P.copy()))
        horizon = self.t - self.history_s
        while len(self._history) > 2 and self._history[1][0] < horizon:
            self._history.pop(0)
        while self._applied and self._applied[0].t < self._history[0][0]:
            self._applied.pop(0)

    def _insert_late(self, meas: Measurement) -> bool:
        """Rewind to the newest snapshot at or before meas.t, apply it, replay the later ones."""
        times = [h[0] for h in self._history]
        k = bisect.bisect_right(times, meas.t) - 1
        if k < 0:
            self.stats["too_late"] += 1
            return False
        t_now = self.t
        t_k, x_k, P_k = self._history[k]
        replay = sorted([m for m in self._applied if m.t > t_k] + [meas])
        self._applied = [m for m in self._applied if m.t <= t_k]
        self._history = self._history[:k + 1]
        self.t, self.x, self.P = t_k, x_k.copy(), P_k.copy()
        ok = False
        for m in replay:
            self.predict_to(m.t)
            accepted = self._correct(m)
            if m is meas:
                ok = accepted
            else:
                self.stats["replayed"] += 1
            self._remember(m)
        self.predict_to(t_now)
        return ok

    # ---- convenience measurement models (5.4.3) -------------------------------------------
    def update_wheel_speed(self, t, vx, var=0.05 ** 2):
        """Wheel encoders measure the forward speed vx (5.4.3)."""
        return self.update(t, [vx], [VX], [var], "wheel_speed")

    def update_imu(self, t, yaw_rate, var_rate=0.01 ** 2, yaw=None, var_yaw=0.02 ** 2):
        """IMU yaw rate, and the absolute yaw when a magnetometer gives one (5.4.3)."""
        if yaw is None:
            return self.update(t, [yaw_rate], [OMEGA], [var_rate], "imu")
        return self.update(t, [yaw, yaw_rate], [THETA, OMEGA], [var_yaw, var_rate], "imu")

    def update_pose_fix(self, t, x, y, theta=None, var_xy=1.0, var_theta=0.05 ** 2):
        """An absolute fix (GPS/LGPR in UTM, 5.4.3), with or without heading."""
        if theta is None:
            return self.update(t, [x, y], [X, Y], [var_xy, var_xy], "pose_fix")
        return self.update(t, [x, y, theta], [X, Y, THETA], [var_xy, var_xy, var_theta], "pose_fix")

    def reset_position(self, x: float, y: float, var_xy: float) -> None:
        """Set x, y to an absolute fix, ungated, with variance ``var_xy`` and no correlation to the
        rest of the state: the (re-)initialisation when an LGPR localizer acquires or re-acquires
        its track (5.4.3). The replay history is cut here, so a late measurement cannot undo it."""
        self.x[X], self.x[Y] = float(x), float(y)
        for i in (X, Y):
            self.P[i, :] = 0.0
            self.P[:, i] = 0.0
            self.P[i, i] = float(var_xy)
        self._gated_run.clear()
        self._history = [(self.t, self.x.copy(), self.P.copy())]
        self._applied = []

    @property
    def pose(self) -> np.ndarray:
        return self.x[[X, Y, THETA]].copy()


def make_local_ekf(x0=None, t0=0.0, **kw) -> EKF:
    """Odometry instance (5.4.3): encoders + IMU only; smooth and drifting. Pose starts at x0 or 0."""
    P0 = np.diag([1e-6, 1e-6, 1e-6, 1.0, 1.0, 0.1, 1.0, 1.0])
    return EKF(x0=x0, P0=P0, t0=t0, **kw)


def make_global_ekf(x0=None, t0=0.0, **kw) -> EKF:
    """Global instance (5.4.3): encoders + IMU + absolute fixes; starts uncertain in position."""
    P0 = np.diag([1e4, 1e4, 1.0, 1.0, 1.0, 0.1, 1.0, 1.0])      # 100 m: the first fixes are never gated
    return EKF(x0=x0, P0=P0, t0=t0, **kw)
