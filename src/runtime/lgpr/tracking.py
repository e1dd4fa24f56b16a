"""The tracker both LGPR localizers feed: LGPR fixes -> pose estimates along a run (thesis 5.4.2-5.4.3, Fig. 5-2).

A localizer (the correlation search of 5.4.2 or LGPRNet of 5.6) turns one sweep and a coarse pose
into a ``Fix`` or a "no fix". The ``Tracker`` owns everything between sweeps, for both:

- the coarse pose of the next sweep (``predict``): while tracking, the last estimate moved by the
  motion model; at the start, and after ``lost_after_s`` without an accepted fix, the LGPR unit's
  own GPS (5.8: a coarse GPS prior is enough to disambiguate; 5.6.1: LGPRNet's coarse pose). ``searching``
  tells the localizer to widen its search (the sweep before had no fix, or it re-acquires);
- what a fix becomes (``update``): the estimate of the sweep, or, without a fix, the prediction it
  coasts on.

Motion model, two ways (``fusion``):

- ``"ekf"``, the thesis's (5.4.3): the fixes go through the dual EKF of ``src.runtime.lgpr.fusion``
  (wheel encoders and IMU in both filters, the fixes in the global one). The prediction is the
  global filter's pose, the estimate its pose after the fix; its Mahalanobis gate rejects a fix
  far from the prediction. Needs the run's ``Odometry``.
- ``"none"``: the LGPR fixes alone (how the Localization in Weather evaluation of 5.7.4 scores a
  localizer "directly", and a run without odometry). The prediction extrapolates the tracked body
  point (``lever_m`` in the vehicle frame: the correlation localizer's array centre) along a
  least-squares line through the fixes of the last ``velocity_window_s`` (``velocity``), its yaw
  by the yaw rate of the fixes' own yaws over ``yaw_rate_window_s`` (``yaw_rate``), or with
  ``yaw_from_course`` by the course of the fixes; a fix's yaw is blended into the prediction with
  weight ``yaw_smoothing`` (one correlation sweep sees yaw to ~2 deg).

Gate (ours, both ways): with ``gate_m`` (along, lateral) a fix farther than that from the
prediction while tracking is "no fix"; a fix found by a search (the sweep before had none) outside
it starts a new track, whose velocity forgets the old fixes.

Faults (ours, ARCHITECTURE.md "Errors and safety"): a fix with a non-finite pose (or a sweep at a
non-finite time) is "no fix" and never enters the motion model. With fusion, a global EKF whose
health (src.runtime.ekf) is 'lost' ends the track: the next sweep re-acquires from the GPS prior
(``Prediction.reason`` and ``lost_reason`` say why), and its fix re-initialises the filter.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from src.geometry.angles import wrap_to_pi
from src.runtime.ekf import STATE_BOUND, X
from src.runtime.lgpr.fusion import DualEkf, FusionConfig, Odometry

OK, NO_FIX = "ok", "no fix"
FUSIONS = ("none", "ekf")


@dataclass(frozen=True)
class Fix:
    """One localizer result (5.4.2): the vehicle pose (rear axle, map frame) with what the
    localizer measured of its quality, or "no fix" and the reason.

    ``correlation`` r_AB (Eq. 5.1) and ``overlap`` u_AB (1..11) come from the correlation
    localizer, ``probability`` (the in-window probability, beyond 5.6.2) and ``window_s`` (arc
    lengths of the window's first and last frame) from LGPRNet; ``evaluations`` and ``level`` are
    the correlation search's effort.
    """

    x: float = float("nan")
    y: float = float("nan")
    yaw: float = float("nan")
    roll: float = float("nan")
    pitch: float = float("nan")
    status: str = NO_FIX
    reason: str = ""
    correlation: float = float("nan")
    overlap: int = 0
    probability: float = float("nan")
    evaluations: int = 0
    level: str = ""
    window_s: tuple[float, float] | None = None

    @property
    def ok(self) -> bool:
        return self.status == OK

    @property
    def pose(self) -> np.ndarray | None:
        """(x, y, yaw) of a fix, None for "no fix"."""
        return np.array([self.x, self.y, self.yaw]) if self.ok else None

    def rejected(self, reason: str) -> Fix:
        """The same result turned into "no fix" (a gate refused it)."""
        return replace(self, status=NO_FIX, reason=reason)


@dataclass(frozen=True)
class TrackerConfig:
    """The tracker's tunables (module docstring; none is a thesis number). The defaults are the plain
    constant-velocity tracker; each localizer's run config sets its own (RunConfig of
    src.runtime.lgpr.correlation, LGPRNetRunConfig of src.runtime.lgpr.lgprnet_localizer)."""

    lost_after_s: float = 0.5  # no accepted fix for this long -> back to the LGPR unit's GPS
    fusion: str = "none"  # "ekf": the dual EKF of 5.4.3 (needs odometry); "none": the fixes alone
    ekf: FusionConfig = field(default_factory=FusionConfig)
    velocity_window_s: float = 0.25  # constant-velocity line through the fixes of this window (0: no motion)
    velocity_outlier_m: float | None = None  # refit without fixes farther than this off the line (None: no refit)
    yaw_smoothing: float = 1.0  # weight of a fix's yaw against the predicted yaw (1: the fix's)
    yaw_rate_window_s: float = 0.0  # yaw rate = slope of the fixes' yaws over this window (0: constant yaw)
    max_yaw_rate: float = 1.0  # rad/s clip of that yaw rate
    yaw_from_course: bool = False  # predicted yaw from the course of the fixes
    min_course_speed: float = 1.0  # m/s, used with yaw_from_course
    gate_m: tuple[float, float] | None = None  # (along, lateral) gate about the prediction (None: off)

    def __post_init__(self):
        if self.fusion not in FUSIONS:
            raise ValueError(f"fusion: {self.fusion!r}, expected one of {FUSIONS}")
        if self.gate_m is not None and len(self.gate_m) != 2:
            raise ValueError(f"gate_m: {self.gate_m!r}, expected (along, lateral) in metres or None")


@dataclass(frozen=True)
class Prediction:
    """The coarse pose of a sweep: (x, y, yaw) of the vehicle, where it came from ('track' or
    'gps'), and whether the localizer should search wider (no fix on the sweep before)."""

    pose: np.ndarray
    source: str
    searching: bool
    reason: str = ""   # why the prior is the GPS (lost track, EKF lost), or why it is unusable


class Tracker:
    """See module docstring. Per sweep: ``predict(t, gps_pose)``, localize, ``update(fix)``."""

    def __init__(self, cfg: TrackerConfig | None = None, lever_m: tuple[float, float] = (0.0, 0.0),
                 odometry: Odometry | None = None):
        self.cfg = cfg = cfg or TrackerConfig()
        self.lever_m = (float(lever_m[0]), float(lever_m[1]))
        if cfg.fusion == "ekf" and odometry is None:
            raise ValueError("fusion 'ekf' (thesis 5.4.3) needs the run's wheel encoders and IMU: pass "
                             "odometry=Odometry.from_run(...), or set fusion: none")
        self.ekf = DualEkf(cfg.ekf, odometry) if cfg.fusion == "ekf" else None
        self._hist: list[tuple[float, float, float, float]] = []  # (t, point x, point y, yaw) of accepted fixes
        self._yaw_hist: list[tuple[float, float]] = []  # (t, yaw of the fix itself)
        self._last: tuple[float, float, float, float] | None = None  # (t, x, y, yaw) of the last accepted estimate
        self._rate, self._rate_known = 0.0, False
        self._prev_ok = False
        self._now: tuple[float, Prediction] | None = None
        self.lost_reason = ""  # why the last prediction fell back to the GPS ('' while tracking)

    # -- per sweep ------------------------------------------------------------------------------
    def predict(self, t: float, gps_pose) -> Prediction:
        """The coarse pose of the sweep at ``t``; ``gps_pose`` is the LGPR unit's GPS (vehicle x, y, yaw)."""
        cfg = self.cfg
        reason = ""
        if self._last is None:
            reason = "no track yet"
        elif not np.isfinite(t):
            reason = f"sweep time {t!r} is not finite"
        elif t - self._last[0] > cfg.lost_after_s:
            reason = f"no accepted fix for {t - self._last[0]:.3g} s"
        elif self.ekf is not None:
            health = self.ekf.health(t)
            if health.lost:
                reason = f"EKF lost: {health.reason}"
        pose = None
        if not reason:
            pose = self.ekf.predict(t) if self.ekf is not None else self._constant_velocity(t)
            if not np.all(np.isfinite(pose)):
                reason, pose = "the motion model's prediction is not finite", None
        if pose is not None:
            pred = Prediction(pose, "track", not self._prev_ok)
        else:
            if self._last is not None:
                self._last = None      # the track ends here: the next accepted fix re-acquires
            self._hist.clear()
            self._yaw_hist.clear()
            gps = np.asarray(gps_pose, dtype=np.float64).reshape(-1)[:3]
            if gps.shape != (3,) or not np.all(np.isfinite(gps)):
                reason += "; the GPS prior is not a finite (x, y, yaw)"
            pred = Prediction(gps, "gps", True, reason)
        self.lost_reason = reason
        self._now = (float(t), pred)
        return pred

    def update(self, fix: Fix) -> tuple[Fix, np.ndarray]:
        """The localizer's result for the predicted sweep -> (the fix after the gates, the estimate
        (x, y, yaw)); without a fix the estimate is the prediction (the EKF's, with fusion)."""
        if self._now is None:
            raise RuntimeError("Tracker.update before predict")
        t, pred = self._now
        self._now = None
        cfg = self.cfg
        if fix.ok and not (np.isfinite(t) and np.all(np.isfinite(fix.pose))
                           and abs(fix.x) <= STATE_BOUND[X] and abs(fix.y) <= STATE_BOUND[X]):
            fix = fix.rejected("fix pose or sweep time not finite (or beyond any map coordinate)")
        if fix.ok and cfg.gate_m is not None and pred.source == "track" and _outside(fix.pose, pred.pose, cfg.gate_m):
            if pred.searching:
                self._hist.clear()  # a searched fix away from the old track starts a new one
            else:
                fix = fix.rejected("fix outside the tracking gate")
        if self.ekf is not None:
            estimate, taken = self._fuse(t, pred, fix)
            if not taken:
                fix = fix.rejected("fix outside the EKF's Mahalanobis gate")
        elif fix.ok:
            estimate = self._blend(t, pred, fix)
        else:
            estimate = pred.pose
        self._prev_ok = fix.ok
        return fix, estimate

    # -- internals ------------------------------------------------------------------------------
    def _point(self, x, y, yaw):
        """The tracked body point (``lever_m`` in the vehicle frame) of vehicle poses."""
        c, s = np.cos(yaw), np.sin(yaw)
        lx, ly = self.lever_m
        return x + c * lx - s * ly, y + s * lx + c * ly

    def _vehicle(self, px, py, yaw):
        c, s = np.cos(yaw), np.sin(yaw)
        lx, ly = self.lever_m
        return px - (c * lx - s * ly), py - (s * lx + c * ly)

    def _constant_velocity(self, t: float) -> np.ndarray:
        cfg = self.cfg
        t0, x, y, yaw = self._last
        vx, vy = velocity(self._hist, cfg.velocity_window_s, cfg.velocity_outlier_m)
        dt = t - t0
        yaw_p = yaw + self._rate * dt
        speed = float(np.hypot(vx, vy))
        span = self._hist[-1][0] - self._hist[0][0] if self._hist else 0.0
        if (cfg.yaw_from_course and self._rate_known and speed >= cfg.min_course_speed
                and span >= 0.8 * cfg.velocity_window_s):
            # a car's rear axle moves along its heading; a point lever_x ahead of it also slips
            # sideways by lever_x * yaw_rate, and the fitted velocity is that of the window's middle
            t_mid = 0.5 * (self._hist[0][0] + self._hist[-1][0])
            yaw_c = np.arctan2(vy, vx) - np.arctan2(self.lever_m[0] * self._rate, speed) + self._rate * (t - t_mid)
            if abs(wrap_to_pi(yaw_c - yaw_p)) > np.pi / 2:  # reversing
                yaw_c += np.pi
            yaw_p = float(yaw_p + wrap_to_pi(yaw_c - yaw_p))
        px, py = self._point(x, y, yaw)
        return np.array([*self._vehicle(px + vx * dt, py + vy * dt, yaw_p), yaw_p], dtype=np.float64)

    def _blend(self, t: float, pred: Prediction, fix: Fix) -> np.ndarray:
        """A fix without fusion: its yaw blended into the prediction's while tracking, the vehicle
        origin moved with that yaw about the tracked point."""
        cfg = self.cfg
        a = cfg.yaw_smoothing if pred.source == "track" else 1.0
        if a >= 1.0:
            x, y, yaw = fix.x, fix.y, fix.yaw
        else:
            yaw_p = pred.pose[2]
            yaw = float(yaw_p + a * wrap_to_pi(fix.yaw - yaw_p))
            x, y = (float(v) for v in self._vehicle(*self._point(fix.x, fix.y, fix.yaw), yaw))
        self._hist.append((t, *(float(v) for v in self._point(x, y, yaw)), yaw))
        self._yaw_hist.append((t, fix.yaw))  # the fixes' own yaws: noisy but outside the feedback loop
        rate = yaw_rate(self._yaw_hist, cfg.yaw_rate_window_s, cfg.max_yaw_rate)
        self._rate, self._rate_known = (rate or 0.0), rate is not None
        self._last = (t, float(x), float(y), float(yaw))
        return np.array([x, y, yaw], dtype=np.float64)

    def _fuse(self, t: float, pred: Prediction, fix: Fix) -> tuple[np.ndarray, bool]:
        """A sweep with fusion: (the global EKF's pose after the fix, whether it took the fix)."""
        taken = True
        if fix.ok:
            taken = self.ekf.fuse(t, fix.x, fix.y, fix.yaw, acquire=pred.source == "gps")
        pose = self.ekf.predict(t)
        if fix.ok and taken:
            self._last = (t, *(float(v) for v in pose))
        elif pred.source == "gps":
            pose = pred.pose  # lost (or not yet found): the unit's GPS, as without fusion
        return pose, taken


def velocity(hist: list, window_s: float, outlier_m: float | None = None) -> tuple[float, float]:
    """Planar velocity (vx, vy) of the tracked point: a least-squares line through the (t, x, y, ...)
    fixes of ``hist`` within ``window_s`` of the newest (older ones are dropped from ``hist``, the
    newest two kept), refitted without fixes more than ``outlier_m`` off it. (0, 0) with fewer than
    two fixes, no time span, or ``window_s`` 0 (no motion model)."""
    if window_s <= 0:
        return 0.0, 0.0
    while len(hist) > 2 and hist[-1][0] - hist[0][0] > window_s:
        hist.pop(0)
    if len(hist) < 2:
        return 0.0, 0.0
    h = np.asarray([row[:3] for row in hist], dtype=np.float64)
    t = h[:, 0] - h[-1, 0]
    if np.ptp(t) <= 0:
        return 0.0, 0.0
    keep = np.ones(t.size, dtype=bool)
    for _ in range(1 if outlier_m is None else 2):
        coef = np.polyfit(t[keep], h[keep, 1:3], 1)  # (2, 2): slope and intercept per axis
        if outlier_m is None:
            break
        resid = np.hypot(*(h[:, 1:3] - (np.outer(t, coef[0]) + coef[1])).T)
        new = resid < outlier_m
        if new.sum() < 2 or np.array_equal(new, keep):
            break
        keep = new
    return float(coef[0, 0]), float(coef[0, 1])


def yaw_rate(yaw_hist: list, window_s: float, max_rate: float) -> float | None:
    """Least-squares slope of the fixes' own yaws over the last ``window_s`` (clipped to
    +-``max_rate``); None while they span less than half the window, or ``window_s`` 0."""
    if window_s <= 0:
        return None
    while len(yaw_hist) > 2 and yaw_hist[-1][0] - yaw_hist[0][0] > window_s:
        yaw_hist.pop(0)
    h = np.asarray(yaw_hist)
    if len(h) < 3 or np.ptp(h[:, 0]) < 0.5 * window_s:
        return None
    rate = np.polyfit(h[:, 0] - h[-1, 0], np.unwrap(h[:, 1]), 1)[0]
    return float(np.clip(rate, -max_rate, max_rate))


def _outside(pose: np.ndarray, prediction: np.ndarray, gate_m: tuple[float, float]) -> bool:
    """Whether ``pose`` lies outside the (along, lateral) gate about ``prediction`` (x, y, yaw)."""
    c, s = np.cos(prediction[2]), np.sin(prediction[2])
    dx, dy = pose[0] - prediction[0], pose[1] - prediction[1]
    return bool(abs(c * dx + s * dy) > gate_m[0] or abs(-s * dx + c * dy) > gate_m[1])
