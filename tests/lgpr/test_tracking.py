"""The tracker both LGPR localizers feed, and the dual EKF behind it (thesis 5.4.2-5.4.3), on known answers.

A straight drive at 10 m/s heading 30 deg: wheel encoders (1 cm steps, 100 Hz) and IMU (yaw rate,
magnetometer yaw) as the GROUNDED odometry files hold them, and LGPR fixes at 50 Hz with known
Gaussian noise.
"""

import numpy as np
import pytest

from src.runtime.lgpr.fusion import DualEkf, FusionConfig, Odometry
from src.runtime.lgpr.tracking import NO_FIX, OK, Fix, Tracker, TrackerConfig, velocity, yaw_rate

SPEED, HEADING, X0, Y0 = 10.0, np.radians(30.0), 457100.0, 5430100.0
FIX_STD = 0.05
LEVER = (-1.1, 0.0)  # the correlation localizer's array centre


def truth(t):
    return np.array([X0 + SPEED * t * np.cos(HEADING), Y0 + SPEED * t * np.sin(HEADING), HEADING])


def odometry(duration=12.0, seed=0) -> Odometry:
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration, 0.01)
    return Odometry(t, np.floor(SPEED * t / 0.01) * 0.01, t, rng.normal(0.0, 0.003, t.size),
                    HEADING + rng.normal(0.0, 0.003, t.size))


def fix_at(t, rng, offset=(0.0, 0.0)) -> Fix:
    x, y, yaw = truth(t)
    return Fix(x + rng.normal(0, FIX_STD) + offset[0], y + rng.normal(0, FIX_STD) + offset[1],
               yaw + rng.normal(0, 0.02), status=OK, correlation=0.8, overlap=11)


def drive(tracker, times, fix_for, gps_offset=(0.8, -0.6)):
    """Run ``tracker`` over ``times``; ``fix_for(k, t)`` gives the localizer's result of sweep k."""
    out = []
    for k, t in enumerate(times):
        gps = truth(t) + [*gps_offset, 0.0]
        pred = tracker.predict(t, gps)
        fix, est = tracker.update(fix_for(k, t))
        out.append((t, pred, fix, est))
    return out


def planar_errors(rows):
    return np.array([np.hypot(*(est[:2] - truth(t)[:2])) for t, _, _, est in rows])


@pytest.fixture
def ekf_tracker():
    return Tracker(TrackerConfig(fusion="ekf"), LEVER, odometry())


def test_fused_error_shrinks_below_the_fix_noise(ekf_tracker):
    rng = np.random.default_rng(1)
    times = np.arange(0.1, 10.0, 0.02)
    rows = drive(ekf_tracker, times, lambda k, t: fix_at(t, rng))
    raw_rng = np.random.default_rng(1)
    raw = np.array([np.hypot(*(fix_at(t, raw_rng).pose[:2] - truth(t)[:2])) for t in times])
    fused = planar_errors(rows)[100:]  # after 2 s
    assert raw[100:].mean() == pytest.approx(FIX_STD * np.sqrt(np.pi / 2), rel=0.15)  # Rayleigh mean of the noise
    assert fused.mean() < 0.5 * raw[100:].mean()
    assert all(fix.ok for _, _, fix, _ in rows)
    assert rows[0][1].source == "gps" and all(pred.source == "track" for _, pred, _, _ in rows[1:])
    # without fusion the estimate is the fix itself: no shrinking
    plain = Tracker(TrackerConfig(), LEVER)
    rng = np.random.default_rng(1)
    assert planar_errors(drive(plain, times, lambda k, t: fix_at(t, rng)))[100:].mean() == pytest.approx(
        raw[100:].mean(), rel=1e-6)


def test_a_burst_of_wrong_fixes_is_gated(ekf_tracker):
    rng = np.random.default_rng(2)
    times = np.arange(0.1, 6.0, 0.02)
    burst = range(150, 158)  # 8 sweeps, a false peak 0.8 m to the side
    rows = drive(ekf_tracker, times, lambda k, t: fix_at(t, rng, (0.0, 0.8) if k in burst else (0.0, 0.0)))
    gated = [rows[k][2] for k in burst]
    assert all(not f.ok and "Mahalanobis" in f.reason for f in gated)
    assert all(rows[k][2].ok for k in range(160, len(rows)))
    assert planar_errors(rows)[140:170].max() < 0.1  # it coasted through on the odometry
    # the box gate of the plain tracker refuses a wrong fix while tracking; the next, found by a
    # search after a no-fix sweep, starts a new track (the LGPRNet localizer's policy)
    plain = Tracker(TrackerConfig(gate_m=(0.5, 0.25)), LEVER)
    rng = np.random.default_rng(2)
    rows = drive(plain, times, lambda k, t: fix_at(t, rng, (0.0, 0.8) if k in burst else (0.0, 0.0)))
    assert not rows[150][2].ok and "tracking gate" in rows[150][2].reason
    np.testing.assert_allclose(rows[150][3], rows[150][1].pose)  # it coasts on the prediction
    assert rows[151][1].searching and rows[151][2].ok


@pytest.mark.parametrize("fusion", ["none", "ekf"])
def test_lost_after_the_configured_time_without_fixes(fusion):
    cfg = TrackerConfig(fusion=fusion, lost_after_s=0.5)
    tracker = Tracker(cfg, LEVER, odometry() if fusion == "ekf" else None)
    rng = np.random.default_rng(3)
    times = np.arange(0.1, 6.0, 0.02)
    gap = (times >= 3.0) & (times < 4.0)  # no fix for 1 s
    rows = drive(tracker, times, lambda k, t: Fix(reason="test: no fix") if gap[k] else fix_at(t, rng))
    last_fix = times[~gap & (times < 3.0)][-1]
    for k, (t, pred, fix, est) in enumerate(rows):
        if 3.0 <= t < 4.0:
            want = "track" if t - last_fix <= 0.5 else "gps"
            assert pred.source == want and pred.searching == (want == "gps" or gap[k - 1])
            assert not fix.ok and fix.status == NO_FIX
            if want == "gps":  # lost: the estimate is the unit's GPS, as it is the prior
                np.testing.assert_allclose(est, truth(t) + [0.8, -0.6, 0.0])
            else:  # coasting: the motion model carries the estimate
                assert np.hypot(*(est[:2] - truth(t)[:2])) < 0.15
    after = [r for r in rows if r[0] >= 4.0]
    assert after[0][1].source == "gps" and after[1][1].source == "track" and not after[1][1].searching
    assert planar_errors(after[5:]).max() < 0.2  # re-acquired from the GPS prior


def test_reacquisition_sets_the_position_whatever_the_filter_believed():
    tracker = Tracker(TrackerConfig(fusion="ekf", lost_after_s=0.3), LEVER, odometry())
    rng = np.random.default_rng(4)
    times = np.arange(0.1, 4.0, 0.02)
    # the track is 3 m off until 1.5 s (a wrong acquisition), then no fix, then right fixes
    rows = drive(tracker, times, lambda k, t: fix_at(t, rng, (3.0, 0.0)) if t < 1.5 else
                 (Fix() if t < 2.0 else fix_at(t, rng)))
    first = next(r for r in rows if r[0] >= 2.0)
    assert first[1].source == "gps" and first[2].ok
    assert np.hypot(*(first[3][:2] - truth(first[0])[:2])) < 4 * FIX_STD


def test_local_filter_ignores_the_fixes_and_stays_smooth():
    ekf = DualEkf(FusionConfig(), odometry())
    rng = np.random.default_rng(5)
    steps = []
    prev = None
    for k, t in enumerate(np.arange(0.1, 5.0, 0.02)):
        ekf.predict(t)
        f = fix_at(t, rng)
        ekf.fuse(t, f.x, f.y, f.yaw, acquire=k == 0)
        ekf.local.predict_to(t)
        if prev is not None:
            steps.append(np.hypot(*(ekf.local.pose[:2] - prev)))
        prev = ekf.local.pose[:2]
    # the local pose starts at the origin (odometry frame) and moves 0.2 m a sweep, no jumps
    assert np.allclose(steps[50:], SPEED * 0.02, atol=0.01)
    assert np.hypot(*ekf.local.pose[:2]) == pytest.approx(SPEED * t, rel=0.01)
    assert np.hypot(*(ekf.glob.pose[:2] - truth(t)[:2])) < 2 * FIX_STD  # the global one is in UTM


def test_encoder_speed_has_no_lag_under_acceleration():
    t = np.arange(0.0, 5.0, 0.01)
    odo = Odometry(t, np.floor((2.0 * t + 0.5 * 1.5 * t * t) / 0.01) * 0.01, t, 0 * t, 0 * t)
    ts, v = odo.speeds(0.2)
    assert ts[0] == pytest.approx(0.2) and np.all(np.diff(ts) > 0)
    np.testing.assert_allclose(v, 2.0 + 1.5 * ts, atol=0.2)  # the speed at the newest sample (1 cm steps)
    assert abs(np.mean(v - (2.0 + 1.5 * ts))) < 0.005


def test_fusion_needs_odometry_and_a_known_mode():
    with pytest.raises(ValueError, match="odometry"):
        Tracker(TrackerConfig(fusion="ekf"))
    with pytest.raises(ValueError, match="fusion"):
        TrackerConfig(fusion="kalman")
    with pytest.raises(RuntimeError, match="before predict"):
        Tracker().update(Fix())


def test_velocity_and_yaw_rate_known_answers():
    hist = [(t, 1.0 + 2.0 * t, -0.5 * t, 0.0) for t in np.arange(0.0, 1.0, 0.05)]
    assert velocity(hist, 0.25) == pytest.approx((2.0, -0.5), abs=1e-9)
    assert hist[0][0] >= 0.95 - 0.25 - 1e-9  # older fixes dropped
    assert velocity([(0.0, 1.0, 1.0)], 0.25) == (0.0, 0.0)
    assert velocity(list(hist), 0.0) == (0.0, 0.0)  # window 0: no motion model
    two = [(0.0, 0.0, 0.0), (0.6, 3.0, 0.0)]  # the newest two are kept, however far apart
    assert velocity(two, 0.25) == pytest.approx((5.0, 0.0))
    bad = [(t, 2.0 * t + (0.5 if k == 3 else 0.0), 0.0) for k, t in enumerate(np.arange(0.0, 0.25, 0.02))]
    assert velocity(list(bad), 0.25, outlier_m=0.2) == pytest.approx((2.0, 0.0), abs=1e-9)
    assert velocity(list(bad), 0.25)[0] != pytest.approx(2.0, abs=0.05)
    yaws = [(t, 0.3 + 0.2 * t) for t in np.arange(0.0, 1.0, 0.02)]
    assert yaw_rate(yaws, 0.75, 1.0) == pytest.approx(0.2, abs=1e-9)
    assert yaw_rate(list(yaws), 0.75, 0.1) == pytest.approx(0.1)  # clipped
    assert yaw_rate(yaws[:5], 0.75, 1.0) is None and yaw_rate(yaws, 0.0, 1.0) is None


def test_plain_tracker_extrapolates_the_tracked_point():
    cfg = TrackerConfig(yaw_rate_window_s=0.75, yaw_smoothing=0.2)
    tracker = Tracker(cfg, LEVER)
    times = np.arange(0.0, 1.0, 0.02)
    drive(tracker, times, lambda k, t: Fix(*truth(t), status=OK))
    pred = tracker.predict(1.0, truth(1.0))
    np.testing.assert_allclose(pred.pose, truth(1.0), atol=1e-6)  # constant velocity, constant yaw
    assert pred.source == "track" and not pred.searching


def test_fix_type():
    f = Fix(1.0, 2.0, 0.5, status=OK, probability=0.9, window_s=(1.0, 4.5))
    np.testing.assert_allclose(f.pose, [1.0, 2.0, 0.5])
    g = f.rejected("fix outside the tracking gate")
    assert not g.ok and g.pose is None and g.probability == 0.9 and "gate" in g.reason
    assert Fix().status == NO_FIX and Fix().pose is None
