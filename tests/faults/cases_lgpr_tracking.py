"""Fault cases of the LGPR tracker and its dual EKF (src/runtime/lgpr/tracking.py, fusion.py; thesis
5.4.2-5.4.3): non-finite or absurd fixes, sweep times and GPS priors; odometry with NaN, 1e200
and clock-jumping samples; a global EKF that goes lost; bad fusion parameters.

A bad fix is "no fix" and never enters the motion model; the estimate stays finite; a lost EKF
ends the track and the tracker re-acquires from the GPS prior, saying why."""

from __future__ import annotations

import numpy as np

from tests.faults.harness import Case

C = "lgpr_tracking"
NAN, INF = float("nan"), float("inf")
SPEED, HEADING, X0, Y0 = 10.0, np.radians(30.0), 457100.0, 5430100.0
LEVER = (-1.1, 0.0)


def truth(t):
    return np.array([X0 + SPEED * t * np.cos(HEADING), Y0 + SPEED * t * np.sin(HEADING), HEADING])


def odometry(duration=4.0, seed=0, speed_fault=None, rate_fault=None, time_fault=None):
    """A straight drive's encoders (1 cm steps, 100 Hz) and IMU (as tests/lgpr/test_tracking.py);
    the ``*_fault(t, values)`` callables may break samples."""
    from src.runtime.lgpr.fusion import Odometry

    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration, 0.01)
    dist = np.floor(SPEED * t / 0.01) * 0.01
    rate = rng.normal(0.0, 0.003, t.size)
    yaw = HEADING + rng.normal(0.0, 0.003, t.size)
    t_enc, t_imu = t.copy(), t.copy()
    if speed_fault is not None:
        dist = speed_fault(t, dist)
    if rate_fault is not None:
        rate = rate_fault(t, rate)
    if time_fault is not None:
        t_enc, t_imu = time_fault(t_enc), time_fault(t_imu)
    return Odometry(t_enc, dist, t_imu, rate, yaw)


def fix_at(t, rng, **override):
    from src.runtime.lgpr.tracking import OK, Fix

    x, y, yaw = truth(t)
    vals = dict(x=x + rng.normal(0, 0.05), y=y + rng.normal(0, 0.05), yaw=yaw + rng.normal(0, 0.02))
    vals.update(override)
    return Fix(**vals, status=OK, correlation=0.8, overlap=11)


def drive(tracker, times, fix_for, gps_for=lambda t: truth(t) + [0.8, -0.6, 0.0]):
    rows = []
    for k, t in enumerate(times):
        pred = tracker.predict(t, gps_for(t))
        fix, est = tracker.update(fix_for(k, t))
        rows.append((t, pred, fix, est))
    return rows


def tracker(fusion="ekf", odo=None, **cfg):
    from src.runtime.lgpr.tracking import Tracker, TrackerConfig

    return Tracker(TrackerConfig(fusion=fusion, **cfg), LEVER, (odo or odometry()) if fusion == "ekf" else None)


def _bad_fix(fusion, **override):
    def run(tmp):
        rng = np.random.default_rng(0)
        tr = tracker(fusion)
        times = np.arange(0.1, 2.0, 0.02)
        rows = drive(tr, times, lambda k, t: fix_at(t, rng, **override) if 40 <= k < 45 else fix_at(t, rng))
        return tr, rows
    return run


def _bad_rejected(res) -> bool:
    tr, rows = res
    for k in range(40, 45):
        assert not rows[k][2].ok and "not finite" in rows[k][2].reason, rows[k][2]
    for t, pred, fix, est in rows:
        assert np.all(np.isfinite(est)) and np.all(np.isfinite(pred.pose)), f"t={t}: {est}"
    assert np.hypot(*(rows[-1][3][:2] - truth(rows[-1][0])[:2])) < 0.3
    if tr.ekf is not None:
        assert np.all(np.isfinite(tr.ekf.glob.x)) and np.all(np.isfinite(tr.ekf.glob.P))
    return True


def _nan_sweep_time(fusion):
    def run(tmp):
        rng = np.random.default_rng(1)
        tr = tracker(fusion)
        drive(tr, np.arange(0.1, 1.0, 0.02), lambda k, t: fix_at(t, rng))
        pred = tr.predict(NAN, truth(1.0))
        fix, est = tr.update(fix_at(1.0, rng))
        after = drive(tr, np.arange(1.02, 1.5, 0.02), lambda k, t: fix_at(t, rng))
        return pred, fix, est, after
    return run


def _nan_time_safe(res) -> bool:
    pred, fix, est, after = res
    assert pred.source == "gps" and "not finite" in pred.reason
    assert not fix.ok and np.all(np.isfinite(est))
    assert all(np.all(np.isfinite(r[3])) for r in after)
    assert np.hypot(*(after[-1][3][:2] - truth(after[-1][0])[:2])) < 0.3
    return True


def _ekf_lost_reacquires(tmp):
    """The encoders stop for 6 s (their samples NaN): the global EKF goes lost, the tracker re-acquires."""
    def speed_fault(t, dist):
        d = dist.copy()
        d[(t >= 1.0) & (t < 7.0)] = NAN
        return d
    rng = np.random.default_rng(2)
    tr = tracker("ekf", odometry(duration=8.0, speed_fault=speed_fault))
    rows = drive(tr, np.arange(0.1, 7.5, 0.02), lambda k, t: fix_at(t, rng))
    return tr, rows


def _reacquired(res) -> bool:
    tr, rows = res
    lost = [r for r in rows if "EKF lost" in r[1].reason]
    assert lost, "the tracker never acted on the EKF's health"
    assert all(r[1].source == "gps" and r[1].searching for r in lost)
    assert all(np.all(np.isfinite(r[3])) for r in rows)
    return True


def _odometry_faults(**faults):
    def run(tmp):
        rng = np.random.default_rng(3)
        tr = tracker("ekf", odometry(**faults))
        rows = drive(tr, np.arange(0.1, 3.0, 0.02), lambda k, t: fix_at(t, rng))
        return tr, rows
    return run


def _finite_and_close(res) -> bool:
    tr, rows = res
    assert all(np.all(np.isfinite(r[3])) for r in rows)
    assert np.all(np.isfinite(tr.ekf.glob.x)) and np.all(np.isfinite(tr.ekf.local.x))
    assert np.hypot(*(rows[-1][3][:2] - truth(rows[-1][0])[:2])) < 0.5
    return True


def _gps_prior_nan(tmp):
    rng = np.random.default_rng(4)
    tr = tracker("none")
    pred = tr.predict(0.1, [NAN, NAN, NAN])
    fix, est = tr.update(fix_at(0.1, rng))
    return pred, fix, est


def _fuse(x, y, yaw, acquire):
    def run(tmp):
        from src.runtime.lgpr.fusion import DualEkf, FusionConfig

        ekf = DualEkf(FusionConfig(), odometry())
        p = truth(0.5)
        assert ekf.fuse(0.5, *p, acquire=True)
        before = ekf.glob.x.copy()
        return ekf.fuse(0.52, x, y, yaw, acquire=acquire), ekf, before
    return run


def _fuse_refused(res) -> bool:
    ok, ekf, before = res
    assert ok is False
    assert np.all(np.isfinite(ekf.glob.x)) and np.allclose(ekf.glob.x[:2], before[:2], atol=0.5)
    return True


def _fusion_cfg(**kw):
    def run(tmp):
        from src.runtime.lgpr.fusion import FusionConfig

        return FusionConfig(**kw)
    return run


def cases() -> list[Case]:
    def safe(name, run, check, finding="LGPR tracker: act on the EKF health, reject non-finite fixes"):
        return Case(C, name, run, expect="safe", check=check, finding=finding, timeout_s=10)

    def err(name, run, mentions):
        return Case(C, name, run, expect="error", mentions=mentions, timeout_s=5)

    return [
        safe("fix_nan_x_plain", _bad_fix("none", x=NAN), _bad_rejected),
        safe("fix_inf_yaw_plain", _bad_fix("none", yaw=INF), _bad_rejected),
        safe("fix_1e300_plain", _bad_fix("none", x=1e300, y=-1e300), _bad_rejected),
        safe("fix_nan_x_ekf", _bad_fix("ekf", x=NAN), _bad_rejected),
        safe("fix_nan_yaw_ekf", _bad_fix("ekf", yaw=NAN), _bad_rejected),
        safe("fix_1e300_ekf", _bad_fix("ekf", x=1e300), _bad_rejected),
        safe("sweep_time_nan_plain", _nan_sweep_time("none"), _nan_time_safe),
        safe("sweep_time_nan_ekf", _nan_sweep_time("ekf"), _nan_time_safe),
        safe("ekf_lost_reacquires_from_gps", _ekf_lost_reacquires, _reacquired,
             "Report a health state (ok / degraded / lost) that the stack and the LGPR tracker act on"),
        safe("odometry_nan_yaw_rates", _odometry_faults(rate_fault=lambda t, r: np.where((t > 1) & (t < 1.5), NAN, r)),
             _finite_and_close, "The EKF can be poisoned into a permanent NaN state"),
        safe("odometry_1e200_yaw_rates", _odometry_faults(rate_fault=lambda t, r: np.where((t > 1) & (t < 1.2), 1e200, r)),
             _finite_and_close, "After 12 wheel speeds of 1e200 the state is NaN"),
        safe("odometry_clock_jump", _odometry_faults(time_fault=lambda t: np.where(t > 2.9, t + 1e9, t)),
             _finite_and_close, "One timestamp jump hangs the EKF"),
        safe("gps_prior_nan_at_start", _gps_prior_nan,
             lambda r: r[0].source == "gps" and "GPS prior" in r[0].reason and r[1].ok and np.all(np.isfinite(r[2]))),
        safe("dual_ekf_fuse_nan", _fuse(NAN, Y0, HEADING, False), _fuse_refused),
        safe("dual_ekf_acquire_nan", _fuse(X0, NAN, HEADING, True), _fuse_refused),
        safe("dual_ekf_acquire_inf_yaw", _fuse(X0, Y0, INF, True), _fuse_refused),
        err("fusion_fix_std_zero", _fusion_cfg(fix_std_m=0.0), ("FusionConfig.fix_std_m",)),
        err("fusion_wheel_std_nan", _fusion_cfg(wheel_speed_std_mps=NAN), ("FusionConfig.wheel_speed_std_mps",)),
        err("fusion_gate_probability_0", _fusion_cfg(gate_probability=0.0), ("FusionConfig.gate_probability",)),
    ]
