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

Beyond the thesis (ours): what keeps the filter, and the control loops fed by it, safe on bad
input (ARCHITECTURE.md "Errors and safety"). Nothing here raises for a bad sensor value; only a
wrong shape (a programming error) or bad constructor parameters raise a project error.

- Validation: a measurement with a non-finite value, stamp or covariance, a covariance that is
  not symmetric positive definite (a zero, negative or NaN variance) or beyond ``MAX_VARIANCE``,
  or a value beyond the physical bounds (``STATE_BOUND``: 1e8 m, 1e4 rad, 100 m/s, 10 rad/s, 100 m/s^2)
  is rejected (``stats['invalid']``) and never touches the state.
- Gating: an innovation with Mahalanobis d^2 above the chi-square quantile ``gate_probability``
  is rejected (``stats['gated']``). The test is ``not (d2 <= gate)``: a NaN distance is rejected.
- No forced acceptance. The rejected measurements of each sensor since its last accepted one
  are kept with their innovations. When at least ``cluster_size`` of them, spanning
  ``cluster_min_span_s`` within ``cluster_window_s``, agree with each other within their
  covariances, the states they measure are reset to the prediction plus their fitted innovation
  (``stats['cluster_resets']``, ``last_reset``): a true jump, or a state that went wrong, is
  recovered; an inconsistent outlier burst never is. Pose states (x, y, theta) must agree on one
  offset (a jump); rates (velocities, yaw rate) may follow a line in time (braking the model's
  acceleration has not caught up with), whose slope is the acceleration error; such a reset must
  imply less than ``MAX_RESET_ACCEL_MPS2`` since the last accepted value (a speed glitch is not
  one). A position reset cannot be confirmed by the sensor that caused it: health stays
  'degraded' for ``reset_hold_s``, as it does after an accepted fix that moved the position more
  than ``jump_degraded_m`` (the state, or the fix, was that far off). A sensor that is consistently
  wrong for longer than the hold is, to this filter, a true jump: only another sensor can tell.
- Time: a stamp farther than ``max_time_jump_s`` from the filter time, forward or backward, is a
  clock jump: that measurement is rejected (``stats['time_jump']``); ``time_jump_confirm``
  consecutive stamps on one new time base reset the clock to it (``stats['time_resets']``): the
  state is not propagated over the gap, the covariances of the velocities and the pose are
  inflated to "unknown" (``TIME_RESET_RATE_VAR``, ``TIME_RESET_POSE_VAR``), and health is 'lost' until the filter measures
  again. A repeated stamp (t equal to the filter time) is applied without prediction; an older one
  within the history rewinds and replays (below); older than the history, it is dropped
  (``stats['too_late']``). Non-finite stamps are rejected (``stats['bad_time']``). One prediction
  takes at most ``MAX_SUBSTEPS`` sub-steps, so no call's work is unbounded.
- State guard: a prediction or correction that would leave x or P non-finite or beyond
  ``STATE_BOUND`` is not applied; a state found so (written from outside) goes back to the newest
  good snapshot. Either way health is 'lost' until the filter measures again (``stats['restored']``).
- Health (``health``, ``health_at(t)``): 'ok' / 'degraded' / 'lost' with a reason, from the time
  since the last accepted position fix (filters that take fixes), the position covariance,
  consecutive rejected fixes, the time since the last accepted speed, and the events above.

Out-of-order measurements: the filter keeps a short history of (time, state, covariance) and the
measurements applied since; a measurement older than the filter time rewinds to the snapshot
before it and replays the rest. Measurements older than the history are dropped and counted.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field, fields

import numpy as np
from scipy.stats import chi2

from src.geometry.angles import wrap_to_pi
from src.utils.config import ConfigError
from src.utils.errors import MapliteError

X, Y, THETA, VX, VY, OMEGA, AX, AY = range(8)
ANGLE_STATES = (THETA,)
POSE_STATES = (X, Y, THETA)
THESIS_PROCESS_NOISE = (0.5e-2, 0.5e-2, 6e-2, 2.5e-2, 2.5e-2, 2e-2, 1e-2, 1e-2)   # 5.4.3 diag(w)

OK, DEGRADED, LOST = "ok", "degraded", "lost"

# ours: hard physical bounds of a state or measured value (x, y: beyond any UTM coordinate; an
# angle of 1e4 rad is no heading; 100 m/s; 10 rad/s; 100 m/s^2 = 10 g); a value beyond them is a
# broken sensor or a broken state
STATE_BOUND = np.array([1e8, 1e8, 1e4, 100.0, 100.0, 10.0, 100.0, 100.0])
_BOUND = STATE_BOUND.tolist()
MAX_VARIANCE = 1e12          # ours: a measurement variance above this carries no information
MAX_SUBSTEPS = 1000          # ours: sub-steps of one prediction at most (bounds the work per call)
MAX_HISTORY = 2000           # ours: snapshots kept for late measurements at most (bounds a replay)
MAX_CLUSTER = 200            # ours: rejected measurements kept per sensor at most
MAX_RESET_ACCEL_MPS2 = 15.0  # ours: a speed reset implying more than 1.5 g since the last accepted speed is a glitch
TIME_RESET_POSE_VAR = 1e4    # ours: (100 m)^2, the global filter's initial position variance, after a clock jump
TIME_RESET_RATE_VAR = np.array([0, 0, 0, 400.0, 400.0, 4.0, 1.0, 1.0])  # ours: ... and (20 m/s)^2, (2 rad/s)^2, (1 m/s^2)^2


class EkfError(MapliteError, ValueError):
    """A measurement of the wrong shape handed to the EKF (a caller's bug, not a sensor fault)."""


@dataclass(frozen=True)
class EkfGuards:
    """Tunables of the filter's fault handling (module docstring); none is a thesis number."""

    max_time_jump_s: float = 10.0    # ours: a stamp this far from the filter time (either way) is a clock jump
    time_jump_confirm: int = 3       # ours: consecutive stamps on one new time base that reset the clock to it
    cluster_size: int = 10           # ours: agreeing rejected measurements of one sensor that reset what it measures ...
    cluster_min_span_s: float = 0.4  # ours: ... spanning at least this (a 0.24 s burst of 12 bad fixes is no jump) ...
    cluster_window_s: float = 2.0    # ours: ... all within this of the newest
    reset_hold_s: float = 10.0       # ours: health stays 'degraded' this long after a position reset from a cluster ...
    jump_degraded_m: float = 2.0     # ours: ... or after an accepted fix that moved the position more than this
    degraded_rejections: int = 3     # ours: consecutive rejected position fixes that make the health 'degraded'
    fix_degraded_s: float = 2.0      # ours: no accepted position fix for this long: 'degraded' (filters taking fixes) ...
    fix_lost_s: float = 10.0         # ours: ... and 'lost'
    pos_std_degraded_m: float = 2.0  # ours: position standard deviation (largest axis) beyond which 'degraded' ...
    pos_std_lost_m: float = 10.0     # ours: ... and 'lost' (filters taking fixes)
    speed_degraded_s: float = 1.0    # ours: no accepted speed for this long: 'degraded' (once speeds were offered) ...
    speed_lost_s: float = 5.0        # ours: ... and 'lost'

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ConfigError(f"EkfGuards.{f.name}: {v!r}, expected a finite number > 0")
            if f.type in (int, "int") and not isinstance(v, int):
                raise ConfigError(f"EkfGuards.{f.name}: {v!r}, expected a whole number > 0")
        if self.fix_lost_s < self.fix_degraded_s or self.pos_std_lost_m < self.pos_std_degraded_m \
                or self.speed_lost_s < self.speed_degraded_s:
            raise ConfigError("EkfGuards: each '*_lost' limit must be at least its '*_degraded' one, got "
                              f"fix {self.fix_degraded_s}/{self.fix_lost_s} s, pos_std {self.pos_std_degraded_m}/"
                              f"{self.pos_std_lost_m} m, speed {self.speed_degraded_s}/{self.speed_lost_s} s")


@dataclass(frozen=True)
class Health:
    """The filter's health: 'ok', 'degraded' (usable with care: slow down) or 'lost' (do not drive on it), and why."""

    state: str
    reason: str = ""

    @property
    def ok(self) -> bool:
        return self.state == OK

    @property
    def lost(self) -> bool:
        return self.state == LOST

    def __str__(self) -> str:
        return self.state + (f": {self.reason}" if self.reason else "")


@dataclass(order=True)
class Measurement:
    t: float
    seq: int
    z: np.ndarray = field(compare=False)
    idx: tuple = field(compare=False)
    R: np.ndarray = field(compare=False)
    name: str = field(compare=False, default="")


def _finite_number(v) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and math.isfinite(float(v))


class EKF:
    """The 8-state filter. ``predict_to(t)`` then ``update(...)``, or just ``update`` with a time."""

    def __init__(self, process_noise=THESIS_PROCESS_NOISE, x0=None, P0=None, t0: float = 0.0,
                 gate_probability: float = 0.9999, history_s: float = 1.0, max_dt: float = 0.1,
                 takes_fixes: bool = False, guards: EkfGuards | None = None):
        q = np.asarray(process_noise, dtype=float)
        if q.shape != (8,) or np.any(q < 0) or not np.all(np.isfinite(q)):
            raise ConfigError(f"EKF process_noise: {q.tolist()}, expected 8 finite non-negative values (5.4.3 diag(w))")
        x = np.zeros(8) if x0 is None else np.asarray(x0, dtype=float).copy()
        if x.shape != (8,) or not np.all(np.isfinite(x)) or np.any(np.abs(x) > STATE_BOUND):
            raise ConfigError(f"EKF x0: {np.asarray(x0).tolist()}, expected 8 finite values within the state bounds "
                              f"{STATE_BOUND.tolist()}")
        P = np.eye(8) * 1e-3 if P0 is None else np.asarray(P0, dtype=float).copy()
        if P.shape != (8, 8) or not np.all(np.isfinite(P)) or not np.allclose(P, P.T) \
                or np.any(np.linalg.eigvalsh(0.5 * (P + P.T)) < -1e-9):
            raise ConfigError(f"EKF P0: shape {P.shape}, expected an 8 x 8 finite symmetric positive semi-definite matrix")
        if not _finite_number(t0):
            raise ConfigError(f"EKF t0: {t0!r}, expected a finite time (s)")
        if not (_finite_number(gate_probability) and 0 < gate_probability <= 1):
            raise ConfigError(f"EKF gate_probability: {gate_probability!r}, expected a probability in (0, 1]")
        if not (_finite_number(history_s) and history_s >= 0):
            raise ConfigError(f"EKF history_s: {history_s!r}, expected a finite duration >= 0 (s)")
        if not (_finite_number(max_dt) and max_dt > 0):
            raise ConfigError(f"EKF max_dt: {max_dt!r}, expected a finite sub-step > 0 (s)")
        self.q = q
        self.x, self.P, self.P0 = x, P, P.copy()
        self.t = float(t0)
        self.gate_probability = float(gate_probability)
        self.history_s = float(history_s)
        self.max_dt = float(max_dt)   # long gaps are integrated in sub-steps of at most this
        self.guards = guards or EkfGuards()
        self.takes_fixes = bool(takes_fixes)   # health watches the position fixes (the global instance)
        self._gates: dict[int, float] = {}
        self._seq = 0
        self._history: list[tuple[float, np.ndarray, np.ndarray]] = [(self.t, self.x.copy(), self.P.copy())]
        self._applied: list[Measurement] = []
        self.stats = {"accepted": 0, "gated": 0, "too_late": 0, "replayed": 0, "invalid": 0, "cluster_resets": 0,
                      "time_jump": 0, "time_resets": 0, "bad_time": 0, "restored": 0}
        self.last_result = ""            # what happened to the last measurement: accepted | reset | gated | invalid | time | too_late
        self.last_reset: dict | None = None
        self._rejected: dict[str, list] = {}      # sensor -> its rejected measurements since its last accepted one
        self._rejected_run: dict[str, int] = {}   # sensor -> consecutive rejections (gated or invalid)
        self._position_sensors: set[str] = set()
        self._jumps: list[float] = []             # consecutive stamps beyond max_time_jump_s
        self._offered = np.zeros(8, dtype=bool)   # a measurement of this state was ever offered
        self._last_obs = np.full(8, self.t)       # time of the last accepted measurement of each state (start: t0)
        self._n_obs = np.zeros(8, dtype=np.int64)
        self._event: tuple | None = None          # (state, reason, observations of the anchor state then)
        self._position_reset_t = -np.inf
        self._position_jump = (-np.inf, 0.0)      # (time, metres) of the last large accepted position correction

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

    @staticmethod
    def _state_ok(x: np.ndarray, P: np.ndarray) -> bool:
        # |NaN| <= bound is False: the first test also rejects a non-finite x
        return bool((np.abs(x) <= STATE_BOUND).all() and np.isfinite(P).all() and (P.diagonal() >= -1e-9).all())

    def _predict(self, dt: float) -> None:
        x, P = self.x, self.P
        step_max = max(self.max_dt, dt / MAX_SUBSTEPS)
        while dt > 1e-12:
            step = min(dt, step_max)
            x, F = self.transition(x, step)
            P = F @ P @ F.T
            P[np.diag_indices(8)] += self.q * step
            dt -= step
        if self._state_ok(x, P):
            self.x, self.P = x, P
        else:
            self._lose("the prediction left the state non-finite or beyond its bounds; kept the last good state")

    def _lose(self, reason: str) -> None:
        """The state guard tripped: back to the last good state, report lost until the filter measures again."""
        self.stats["restored"] += 1
        if not self._state_ok(self.x, self.P):    # written from outside: the newest good snapshot
            good = [h for h in reversed(self._history) if self._state_ok(h[1], h[2])]
            if good:
                self.x, self.P = good[0][1].copy(), good[0][2].copy()
            else:
                self.x = np.where(np.abs(self.x) <= STATE_BOUND, self.x, 0.0)
                self.P = self.P0.copy()
            self._history = [(self.t, self.x.copy(), self.P.copy())]
            self._applied = []
        self._event = (LOST, reason, self._n_obs[self._anchor()])

    def _check_time(self, t) -> bool:
        """Whether stamp ``t`` can be used now (module docstring: clock jumps and their confirmation)."""
        if not _finite_number(t):
            self.stats["bad_time"] += 1
            return False
        t = float(t)
        g = self.guards
        if abs(t - self.t) <= g.max_time_jump_s:
            self._jumps.clear()
            return True
        self._jumps = (self._jumps + [t])[-g.time_jump_confirm:]
        if len(self._jumps) >= g.time_jump_confirm and max(self._jumps) - min(self._jumps) <= g.max_time_jump_s:
            self._time_reset(max(self._jumps))
            self._jumps.clear()
            return True
        self.stats["time_jump"] += 1
        return False

    def _time_reset(self, t_new: float) -> None:
        gap = t_new - self.t
        self.t = t_new
        for i in (VX, VY, OMEGA, AX, AY):        # the motion over the gap is unknown
            var = max(self.P[i, i], self.P0[i, i], TIME_RESET_RATE_VAR[i])
            self.P[i, :] = 0.0
            self.P[:, i] = 0.0
            self.P[i, i] = var
        for i in POSE_STATES:
            self.P[i, i] = max(self.P[i, i], TIME_RESET_POSE_VAR if i != THETA else np.pi ** 2)
        self._history = [(self.t, self.x.copy(), self.P.copy())]
        self._applied = []
        self._rejected.clear()
        self.stats["time_resets"] += 1
        self._event = (LOST, f"clock jumped by {gap:+.3g} s; the state was not propagated over the gap",
                       self._n_obs[self._anchor()])

    def predict_to(self, t: float) -> bool:
        """Advance the state to time ``t`` (no-op for t <= current time). False when ``t`` is not usable
        (non-finite, or a clock jump not yet confirmed); the state is then left as it was."""
        if not self._check_time(t):
            return False
        self._advance(float(t))
        return True

    def _advance(self, t: float) -> None:
        if not self._state_ok(self.x, self.P):
            self._lose("the state was non-finite or beyond its bounds; restored the last good one")
        if t > self.t:
            self._predict(t - self.t)
            self.t = t

    # ---- measurement update -------------------------------------------------------------
    def _gate(self, m: int) -> float:
        if m not in self._gates:
            self._gates[m] = float(chi2.ppf(self.gate_probability, m)) if self.gate_probability < 1 else np.inf
        return self._gates[m]

    def _correct(self, meas: Measurement, fresh: bool = True) -> bool:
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
            Sinv = None
        if Sinv is None:
            self.stats["invalid"] += 1
            self.last_result = "invalid"
            return False
        d2 = float(y @ Sinv @ y)
        if not (d2 <= self._gate(len(idx))):     # NaN-proof: a NaN distance is rejected
            self.stats["gated"] += 1
            self.last_result = "gated"
            return self._reject(meas, y) if fresh else False
        K = Ph @ Sinv
        x = self.x + K @ y
        x[THETA] = wrap_to_pi(x[THETA])
        # Joseph form keeps P symmetric positive definite
        IKH = np.eye(8)
        IKH[:, idx] -= K
        P = IKH @ self.P @ IKH.T + K @ meas.R @ K.T
        if not self._state_ok(x, P):
            self.stats["invalid"] += 1
            self.last_result = "invalid"
            return False
        if X in idx or Y in idx:
            moved = math.hypot(x[X] - self.x[X], x[Y] - self.x[Y])
            if moved > self.guards.jump_degraded_m:
                self._position_jump = (meas.t, moved)
        self.x, self.P = x, P
        self.stats["accepted"] += 1
        self.last_result = "accepted"
        self._observed(meas)
        return True

    def _observed(self, meas: Measurement) -> None:
        for i in meas.idx:
            if meas.t > self._last_obs[i]:
                self._last_obs[i] = meas.t
            self._n_obs[i] += 1
        if meas.name in self._rejected:
            del self._rejected[meas.name]
        self._rejected_run[meas.name] = 0

    def _reject(self, meas: Measurement, y: np.ndarray) -> bool:
        """A gated fresh measurement: kept with its innovation; True when its sensor's rejected
        measurements now form a consistent cluster and reset the states they measure."""
        g = self.guards
        self._rejected_run[meas.name] = self._rejected_run.get(meas.name, 0) + 1
        kept = self._rejected.setdefault(meas.name, [])
        if kept and kept[-1][3] != meas.idx:
            kept.clear()
        kept.append((meas.t, y.copy(), meas.R, meas.idx))
        while kept and (kept[0][0] < meas.t - g.cluster_window_s or len(kept) > MAX_CLUSTER):
            kept.pop(0)
        sel = None
        for k in range(len(kept) - g.cluster_size, -1, -1):
            if meas.t - kept[k][0] >= g.cluster_min_span_s:
                sel = kept[k:]
                break
        if sel is None:
            return False
        fit = self._cluster_fit(sel)
        if fit is None:
            return False
        offset, slope = fit
        idx = list(meas.idx)
        if VX in idx or VY in idx:       # a speed may only jump as far as a car can accelerate
            for k, i in enumerate(idx):
                if i in (VX, VY):
                    dt = max(meas.t - self._last_obs[i], 1e-3)
                    if abs(offset[k]) / dt > MAX_RESET_ACCEL_MPS2 or abs(slope[k]) > MAX_RESET_ACCEL_MPS2:
                        return False
        self._cluster_reset(meas, sel, offset, slope)
        return True

    def _cluster_fit(self, sel: list) -> tuple[np.ndarray, np.ndarray] | None:
        """(innovation at the newest time, its slope) of a run of rejected measurements when they agree
        within their covariances: one offset for pose states, a line in time for rates. None otherwise."""
        t = np.array([s[0] for s in sel])
        Yv = np.array([s[1] for s in sel])              # (n, m)
        idx = sel[-1][3]
        tau = t - t[-1]
        offset = np.zeros(len(idx))
        slope = np.zeros(len(idx))
        fitted = np.zeros_like(Yv)
        for k, i in enumerate(idx):
            col = Yv[:, k]
            if i in ANGLE_STATES:
                col = np.unwrap(col)
            if i in POSE_STATES or np.ptp(tau) <= 0:
                offset[k] = float(np.mean(col))
            else:
                slope[k], offset[k] = np.polyfit(tau, col, 1)
            fitted[:, k] = offset[k] + slope[k] * tau
            Yv[:, k] = col
        gate = self._gate(len(idx))
        for (_, _, R, _), yi, fi in zip(sel, Yv, fitted):
            r = yi - fi
            d2 = float(r @ np.linalg.solve(R, r))
            if not (d2 <= gate):
                return None
        if not (np.all(np.isfinite(offset)) and np.all(np.isfinite(slope))):
            return None
        return offset, slope

    def _cluster_reset(self, meas: Measurement, sel: list, offset: np.ndarray, slope: np.ndarray) -> None:
        idx = list(meas.idx)
        x, P = self.x.copy(), self.P.copy()
        x[idx] = x[idx] + offset
        x[THETA] = wrap_to_pi(x[THETA])
        touched = list(idx)
        tau = np.array([s[0] for s in sel])
        spread = float(np.sum((tau - tau.mean()) ** 2))
        for k, i in enumerate(idx):
            acc = {VX: AX, VY: AY}.get(i)
            if acc is not None and slope[k] != 0.0:   # the innovation's slope is the acceleration error
                x[acc] += slope[k]
                touched.append(acc)
        for i in touched:
            P[i, :] = 0.0
            P[:, i] = 0.0
        P[np.ix_(idx, idx)] = meas.R
        for k, i in enumerate(idx):
            acc = {VX: AX, VY: AY}.get(i)
            if acc in touched:
                P[acc, acc] = max(meas.R[k, k] / max(spread, 1e-6), self.P[acc, acc])
        if not self._state_ok(x, P):
            return
        self.x, self.P = x, P
        self.stats["cluster_resets"] += 1
        self.last_result = "reset"
        self._history = [(self.t, self.x.copy(), self.P.copy())]
        self._applied = []
        jump = float(np.linalg.norm(offset[[k for k, i in enumerate(idx) if i in (X, Y)]])) if X in idx or Y in idx else 0.0
        self.last_reset = {"t": self.t, "sensor": meas.name, "states": tuple(idx), "n": len(sel),
                           "offset": offset.tolist(), "jump_m": jump}
        if X in idx or Y in idx:
            self._position_reset_t = self.t
        self._observed(meas)

    @staticmethod
    def _valid(z: np.ndarray, idx: tuple, R: np.ndarray, diagonal: bool) -> bool:
        # |NaN| <= bound and 0 < NaN are False: these tests also reject non-finite values
        for v, i, var in zip(z.tolist(), idx, R.diagonal().tolist()):
            if not (abs(v) <= _BOUND[i] and 0.0 < var <= MAX_VARIANCE):
                return False
        if diagonal:
            return True
        if not (np.isfinite(R).all() and np.allclose(R, R.T)):
            return False
        try:
            np.linalg.cholesky(R)
        except np.linalg.LinAlgError:
            return False
        return True

    def update(self, t: float, z, idx, R, name: str = "") -> bool:
        """Fuse measurement ``z`` of states ``idx`` with covariance ``R`` taken at time ``t``.

        Returns True when accepted (or when it completed a consistent cluster that reset the states
        it measures). Invalid input, a bad stamp and gated outliers return False (``last_result``
        says which); nothing raises for bad sensor values, only for wrong shapes (``EkfError``).
        """
        try:
            z = np.atleast_1d(np.asarray(z, dtype=float))
            idx = tuple(int(i) for i in np.atleast_1d(idx))
            R = np.asarray(R, dtype=float)
        except (TypeError, ValueError, OverflowError) as err:
            raise EkfError(f"EKF.update({name or 'measurement'}): {err}; expected numbers") from err
        diagonal = R.ndim <= 1
        R = np.diag(np.atleast_1d(R)) if diagonal else R
        if z.shape != (len(idx),) or R.shape != (len(idx), len(idx)) or not all(0 <= i < 8 for i in idx) \
                or len(set(idx)) != len(idx):
            raise EkfError(f"EKF.update({name or 'measurement'}): z {z.shape}, idx {idx}, R {R.shape}; "
                           "expected z (m,), m distinct state indices in 0..7, R (m,) or (m, m)")
        for i in idx:
            self._offered[i] = True
        if X in idx or Y in idx:
            self.takes_fixes = True
            self._position_sensors.add(name)
        if not self._valid(z, idx, R, diagonal):
            self.stats["invalid"] += 1
            self.last_result = "invalid"
            self._rejected_run[name] = self._rejected_run.get(name, 0) + 1
            return False
        if not self._check_time(t):
            self.last_result = "time"
            self._rejected_run[name] = self._rejected_run.get(name, 0) + 1
            return False
        t = float(t)
        self._seq += 1
        meas = Measurement(t, self._seq, z, idx, R, name)
        if t >= self.t:
            self._advance(t)
            ok = self._correct(meas)
            if self.last_result != "reset":
                self._remember(meas)
            return ok
        return self._insert_late(meas)

    def _remember(self, meas: Measurement) -> None:
        self._applied.append(meas)
        self._history.append((self.t, self.x.copy(), self.P.copy()))
        horizon = self.t - self.history_s
        while len(self._history) > 2 and (self._history[1][0] < horizon or len(self._history) > MAX_HISTORY):
            self._history.pop(0)
        while self._applied and self._applied[0].t < self._history[0][0]:
            self._applied.pop(0)

    def _insert_late(self, meas: Measurement) -> bool:
        """Rewind to the newest snapshot at or before meas.t, apply it, replay the later ones."""
        times = [h[0] for h in self._history]
        k = bisect.bisect_right(times, meas.t) - 1
        if k < 0:
            self.stats["too_late"] += 1
            self.last_result = "too_late"
            return False
        t_now = self.t
        t_k, x_k, P_k = self._history[k]
        replay = sorted([m for m in self._applied if m.t > t_k] + [meas])
        self._applied = [m for m in self._applied if m.t <= t_k]
        self._history = self._history[:k + 1]
        self.t, self.x, self.P = t_k, x_k.copy(), P_k.copy()
        ok = False
        for m in replay:
            self._advance(m.t)
            accepted = self._correct(m, fresh=False)
            if m is meas:
                ok = accepted
                result = self.last_result
            else:
                self.stats["replayed"] += 1
            self._remember(m)
        self._advance(t_now)
        self.last_result = result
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

    def reset_position(self, x: float, y: float, var_xy: float) -> bool:
        """Set x, y to an absolute fix, ungated, with variance ``var_xy`` and no correlation to the
        rest of the state: the (re-)initialisation when an LGPR localizer acquires or re-acquires
        its track (5.4.3). The replay history is cut here, so a late measurement cannot undo it.
        A non-finite or out-of-bounds position or a variance that is not in (0, MAX_VARIANCE]
        changes nothing and returns False."""
        if not (_finite_number(x) and _finite_number(y) and _finite_number(var_xy)
                and abs(float(x)) <= STATE_BOUND[X] and abs(float(y)) <= STATE_BOUND[Y]
                and 0 < float(var_xy) <= MAX_VARIANCE):
            self.stats["invalid"] += 1
            self.last_result = "invalid"
            return False
        self.takes_fixes = True
        self.x[X], self.x[Y] = float(x), float(y)
        for i in (X, Y):
            self.P[i, :] = 0.0
            self.P[:, i] = 0.0
            self.P[i, i] = float(var_xy)
        self._rejected.clear()
        self._rejected_run.clear()
        self._last_obs[[X, Y]] = self.t
        self._n_obs[[X, Y]] += 1
        self._history = [(self.t, self.x.copy(), self.P.copy())]
        self._applied = []
        self.last_result = "accepted"
        return True

    # ---- health ---------------------------------------------------------------------------
    def _anchor(self) -> int:
        """The state whose next accepted measurement ends a 'lost' event: position for a filter
        that takes fixes, else the speed (else the yaw rate)."""
        if self.takes_fixes:
            return X
        return VX if self._offered[VX] or not self._offered[OMEGA] else OMEGA

    @property
    def position_std(self) -> float:
        """Standard deviation of the position along its worst axis (m)."""
        return float(np.sqrt(max(np.linalg.eigvalsh(self.P[:2, :2]).max(), 0.0)))

    @property
    def health(self) -> Health:
        """``health_at`` the filter's own time."""
        return self.health_at(self.t)

    def health_at(self, t: float | None = None) -> Health:
        """The filter's health at time ``t`` (its own time if None or earlier): 'lost' after a clock
        jump or a tripped state guard until it measures again, without a position fix for
        ``fix_lost_s`` or with a position deviation beyond ``pos_std_lost_m`` (filters taking fixes),
        without an accepted speed for ``speed_lost_s``; 'degraded' for the milder limits, consecutive
        rejected fixes and ``reset_hold_s`` after a position reset from a cluster."""
        g = self.guards
        now = self.t if t is None or not _finite_number(t) else max(float(t), self.t)
        lost, degraded = [], []
        if self._event is not None:
            state, reason, n_then = self._event
            if self._n_obs[self._anchor()] > n_then:
                self._event = None
            else:
                (lost if state == LOST else degraded).append(reason)
        if self.takes_fixes:
            std = self.position_std
            since = now - self._last_obs[X]
            run = max((self._rejected_run.get(n, 0) for n in self._position_sensors), default=0)
            if std > g.pos_std_lost_m:
                lost.append(f"position std {std:.3g} m > {g.pos_std_lost_m} m")
            elif std > g.pos_std_degraded_m:
                degraded.append(f"position std {std:.3g} m > {g.pos_std_degraded_m} m")
            if since > g.fix_lost_s:
                lost.append(f"no accepted position fix for {since:.3g} s")
            elif since > g.fix_degraded_s:
                degraded.append(f"no accepted position fix for {since:.3g} s")
            if run >= g.degraded_rejections:
                degraded.append(f"{run} position fixes rejected in a row")
            if now - self._position_reset_t < g.reset_hold_s:
                r = self.last_reset or {}
                degraded.append(f"position reset to a cluster of {r.get('n', '?')} rejected fixes "
                                f"({r.get('jump_m', 0.0):.3g} m jump) {now - self._position_reset_t:.3g} s ago, unconfirmed")
            if now - self._position_jump[0] < g.reset_hold_s:
                degraded.append(f"a fix moved the position {self._position_jump[1]:.3g} m "
                                f"{now - self._position_jump[0]:.3g} s ago")
        if self._offered[VX]:
            since = now - self._last_obs[VX]
            if since > g.speed_lost_s:
                lost.append(f"no accepted speed for {since:.3g} s")
            elif since > g.speed_degraded_s:
                degraded.append(f"no accepted speed for {since:.3g} s")
        if lost:
            return Health(LOST, "; ".join(lost))
        if degraded:
            return Health(DEGRADED, "; ".join(degraded))
        return Health(OK)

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
    kw.setdefault("takes_fixes", True)
    return EKF(x0=x0, P0=P0, t0=t0, **kw)
