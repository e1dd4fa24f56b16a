"""Known-answer tests for the GROUNDED benchmark metrics (thesis 6.3.1, 6.3.2) and the mean
relative error of thesis 5.7.2, cross-checked against evo."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from src.evaluation.metrics.grounded import (
    MultiLaneMetrics,
    WeatherMetrics,
    aggregate_runs,
    lane_direction,
    localization_in_weather,
    match_by_time,
    mean_relative_error,
    multilane_mapping,
    pose_errors,
)

DEG = np.pi / 180.0


def straight(heading=30 * DEG, n=200, step=0.1):
    s = np.arange(n) * step
    return np.column_stack([10 + s * np.cos(heading), -5 + s * np.sin(heading), np.full(n, heading)])


def offset(traj, lat=0.0, lon=0.0, dyaw=0.0):
    """Shift poses by (lon, lat) in the frame of each pose's yaw."""
    c, s = np.cos(traj[:, 2]), np.sin(traj[:, 2])
    out = traj.copy()
    out[:, 0] += lon * c - lat * s
    out[:, 1] += lon * s + lat * c
    out[:, 2] += dyaw
    return out


# ---- Localization in Weather / Multi-lane Mapping ---------------------------------------------
def test_pure_lateral_offset_on_straight_road():
    gt = straight()
    m = localization_in_weather(offset(gt, lat=0.2), gt)
    assert m.t_lat == pytest.approx(0.2, abs=1e-12)
    assert m.t_long == pytest.approx(0.0, abs=1e-12)
    assert m.t_rmse == pytest.approx(0.2, abs=1e-12)
    assert m.theta_rmse == pytest.approx(0.0, abs=1e-12)
    assert m.score == pytest.approx(0.2, abs=1e-12)
    assert m.n == 200


def test_pure_longitudinal_offset_on_straight_road():
    gt = straight()
    m = localization_in_weather(offset(gt, lon=-0.5), gt)
    assert m.t_lat == pytest.approx(0.0, abs=1e-12)
    assert m.t_long == pytest.approx(0.5, abs=1e-12)
    assert m.score == pytest.approx(0.05, abs=1e-12)


def test_yaw_error_across_the_pi_seam():
    gt = straight(heading=179 * DEG)
    est = gt.copy()
    est[:, 2] = -179 * DEG
    m = localization_in_weather(est, gt)
    assert m.theta_rmse == pytest.approx(2 * DEG, abs=1e-12)
    assert m.score == pytest.approx(10 * 2 * DEG, abs=1e-12)
    assert multilane_mapping(est, gt).theta_rmse == pytest.approx(2 * DEG, abs=1e-12)


def test_score_formulas():
    gt = straight()
    est = offset(gt, lat=0.1, lon=1.0, dyaw=0.01)
    w = localization_in_weather(est, gt)
    assert (w.t_lat, w.t_long, w.theta_rmse) == pytest.approx((0.1, 1.0, 0.01), abs=1e-12)
    assert w.score == pytest.approx(0.1 + 0.1 * 1.0 + 10 * 0.01, abs=1e-12)  # Eq. 6.1
    ml = multilane_mapping(est, gt)
    assert ml.t_rmse == pytest.approx(np.hypot(0.1, 1.0), abs=1e-12)
    assert ml.score == pytest.approx(np.hypot(0.1, 1.0) + 10 * 0.01, abs=1e-12)  # Eq. 6.2


def test_decomposition_follows_the_local_tangent_on_a_curve():
    # Anticlockwise circle, radius 20 m; the estimate is 0.3 m outward = 0.3 m to the right.
    # GT yaw is deliberately wrong (constant): the lane direction must come from the path.
    a = np.linspace(0, 1.5 * np.pi, 400)
    gt = np.column_stack([20 * np.cos(a), 20 * np.sin(a), np.zeros_like(a)])
    est = gt.copy()
    est[:, :2] *= 20.3 / 20
    e = pose_errors(est, gt)
    assert np.allclose(e["lat"][1:-1], -0.3, atol=1e-12)
    assert np.allclose(e["long"][1:-1], 0.0, atol=1e-12)
    m = localization_in_weather(est, gt)
    assert m.t_lat == pytest.approx(0.3, abs=1e-4)
    assert m.t_long == pytest.approx(0.0, abs=2e-3)


def test_stationary_vehicle_falls_back_to_gt_yaw():
    gt = np.tile([[3.0, 4.0, 90 * DEG]], (5, 1))
    assert np.allclose(lane_direction(gt), 90 * DEG)
    m = localization_in_weather(offset(gt, lat=0.2), gt)
    assert m.t_lat == pytest.approx(0.2) and m.t_long == pytest.approx(0.0, abs=1e-12)


def test_aggregate_pools_exactly_and_reports_mean_score():
    rng = np.random.default_rng(3)
    runs = []
    for n in (50, 300):
        gt = straight(heading=rng.uniform(-np.pi, np.pi), n=n)
        est = gt + rng.normal(0, [0.1, 0.1, 0.01], size=gt.shape)
        runs.append((est, gt))
    per_run = [localization_in_weather(e, g) for e, g in runs]
    agg = aggregate_runs(per_run)
    errs = [pose_errors(e, g) for e, g in runs]
    lat = np.concatenate([x["lat"] for x in errs])
    lon = np.concatenate([x["long"] for x in errs])
    yaw = np.concatenate([x["dyaw"] for x in errs])
    cat = localization_in_weather(np.vstack([r[0] for r in runs]), np.vstack([r[1] for r in runs]))
    assert isinstance(agg.pooled, WeatherMetrics) and agg.pooled.n == 350
    assert agg.pooled.t_rmse == pytest.approx(cat.t_rmse, rel=1e-12)
    assert agg.pooled.theta_rmse == pytest.approx(cat.theta_rmse, rel=1e-12)
    assert agg.pooled.t_lat == pytest.approx(np.sqrt(np.mean(lat**2)), rel=1e-12)
    assert agg.pooled.t_long == pytest.approx(np.sqrt(np.mean(lon**2)), rel=1e-12)
    assert agg.pooled.score == pytest.approx(
        np.sqrt(np.mean(lat**2)) + 0.1 * np.sqrt(np.mean(lon**2)) + 10 * np.sqrt(np.mean(yaw**2)), rel=1e-12)
    assert agg.mean_score == pytest.approx(np.mean([r.score for r in per_run]))
    ml = aggregate_runs([multilane_mapping(e, g) for e, g in runs])
    assert isinstance(ml.pooled, MultiLaneMetrics)
    assert ml.pooled.t_rmse == pytest.approx(cat.t_rmse, rel=1e-12)


def test_match_by_time_interpolates_gt_and_drops_outside():
    gt_t = np.arange(0, 2.0, 0.01)  # 100 Hz
    heading = 178 * DEG + 4 * DEG * gt_t / 2.0  # crosses +-pi
    gt = np.column_stack([3 * gt_t, np.zeros_like(gt_t), np.angle(np.exp(1j * heading))])
    est_t = np.arange(-0.1, 2.1, 1 / 126)
    true_heading = 178 * DEG + 4 * DEG * est_t / 2.0
    est = np.column_stack([3 * est_t, np.zeros_like(est_t), np.angle(np.exp(1j * true_heading))])
    m = match_by_time(est_t, est, gt_t, gt)
    assert m.dropped == int(np.sum((est_t < 0) | (est_t > gt_t[-1])))
    assert np.allclose(m.gt[:, :2], m.est[:, :2], atol=1e-12)
    assert localization_in_weather(m.est, m.gt).theta_rmse < 1e-9


@pytest.mark.parametrize(
    "est, gt, match",
    [
        (np.zeros((5, 3)), np.zeros((4, 3)), "est has 5 poses but gt has 4"),
        (np.zeros((1, 3)), np.zeros((1, 3)), r"est: got 1 pose"),
        (np.zeros((5, 2)), np.zeros((5, 3)), r"est: got shape \(5, 2\)"),
        (np.array([[0, 0, 0], [1, np.nan, 0], [2, 0, 0.0]]), np.zeros((3, 3)), r"est: rows \[1\] contain NaN"),
        (np.zeros((3, 3)), np.array([[0, 0, 0], [1, 0, np.inf], [2, 0, 0.0]]), r"gt: rows \[1\]"),
    ],
)
def test_bad_input_names_argument_and_form(est, gt, match):
    with pytest.raises(ValueError, match=match) as info:
        localization_in_weather(est, gt)
    assert "expected" in str(info.value)


def test_non_monotonic_timestamps_rejected():
    poses = straight(n=4)
    with pytest.raises(ValueError, match=r"gt_t: timestamps not strictly increasing at row 2"):
        match_by_time([0, 1, 2, 3], poses, [0, 1, 1, 3], poses)
    path = np.column_stack([[0, 2, 1, 3], poses[:, :2]])
    ok = np.column_stack([[0, 1, 2, 3], poses[:, :2]])
    with pytest.raises(ValueError, match="lgpr_map: timestamps not strictly increasing.*expected"):
        mean_relative_error(ok, ok, path, ok)


# ---- independent cross-check: evo --------------------------------------------------------------
def test_translation_rmse_matches_evo():
    from evo.core import metrics, trajectory

    from src.geometry.rotations import quat_from_rpy

    rng = np.random.default_rng(7)
    for _ in range(5):
        n = int(rng.integers(20, 300))
        gt = np.column_stack([np.cumsum(rng.normal(size=(n, 2)), axis=0), rng.uniform(-np.pi, np.pi, n)])
        est = gt + rng.normal(0, [0.5, 0.5, 0.1], size=gt.shape)

        def to_evo(p):
            q = quat_from_rpy(np.zeros(n), np.zeros(n), p[:, 2])[:, [3, 0, 1, 2]]  # wxyz for evo
            return trajectory.PoseTrajectory3D(np.column_stack([p[:, :2], np.zeros(n)]), q, np.arange(n, dtype=float))

        ape = metrics.APE(metrics.PoseRelation.translation_part)
        ape.process_data((to_evo(gt), to_evo(est)))
        ours = localization_in_weather(est, gt).t_rmse
        assert abs(ours - ape.get_statistic(metrics.StatisticsType.rmse)) < 1e-9
        assert abs(multilane_mapping(est, gt).t_rmse - ours) < 1e-12


# ---- property: rigid motion of both trajectories changes nothing --------------------------------
@settings(max_examples=40, deadline=None)
@given(
    angle=st.floats(-np.pi, np.pi),
    tx=st.floats(-1e4, 1e4),
    ty=st.floats(-1e4, 1e4),
    seed=st.integers(0, 2**16),
)
def test_metrics_invariant_to_rigid_motion(angle, tx, ty, seed):
    rng = np.random.default_rng(seed)
    n = 60
    heading = np.cumsum(rng.normal(0, 0.05, n)) + rng.uniform(-np.pi, np.pi)
    xy = np.cumsum(np.column_stack([np.cos(heading), np.sin(heading)]) * 0.5, axis=0)
    gt = np.column_stack([xy, heading])
    est = gt + rng.normal(0, [0.2, 0.2, 0.02], size=gt.shape)

    def move(p):
        c, s = np.cos(angle), np.sin(angle)
        return np.column_stack([c * p[:, 0] - s * p[:, 1] + tx, s * p[:, 0] + c * p[:, 1] + ty, p[:, 2] + angle])

    a, b = localization_in_weather(est, gt), localization_in_weather(move(est), move(gt))
    for field in ("t_rmse", "theta_rmse", "t_lat", "t_long", "score"):
        assert getattr(b, field) == pytest.approx(getattr(a, field), rel=1e-6, abs=1e-7)


# ---- mean relative error (5.7.2) --------------------------------------------------------------
def _drive(v0, amp, phase, rate, t0, duration=40.0, jitter=0.0):
    """Arc-length parameter of a drive with a varying speed, sampled at ``rate`` from clock ``t0``."""
    t = np.arange(0.0, duration, 1.0 / rate) + jitter
    s = v0 * t + amp / 0.4 * (1 - np.cos(0.4 * t + phase)) - amp / 0.4 * (1 - np.cos(phase))
    return t + t0, s


def _scenario(route, tangent_of, e_of, off_map, off_test, lane_shift=0.0):
    """GNSS (100 Hz) and LGPR (126 Hz) paths of a map and a test drive along ``route(s)``.

    The LGPR frame is the RTK frame shifted by a constant c (the map's uncorrected GPS); the LGPR
    test estimates carry the error e_of(s). The test drive may run ``lane_shift`` m to the left.
    """
    c = np.array([1.3, -0.6])

    def left(s):
        u = tangent_of(s)
        return np.column_stack([-u[:, 1], u[:, 0]])

    tg, sg = _drive(6.0, 2.0, 0.0, 100.0, 100.0)
    tl, sl = _drive(6.0, 2.0, 0.0, 126.0, 100.0 + off_map, jitter=0.003)
    gnss_map = np.column_stack([tg, route(sg)])
    lgpr_map = np.column_stack([tl, route(sl) + c])
    tg, sg = _drive(5.0, 1.5, 1.0, 100.0, 500.0)
    tl, sl = _drive(5.0, 1.5, 1.0, 126.0, 500.0 + off_test, jitter=0.005)
    gnss_test = np.column_stack([tg, route(sg) + lane_shift * left(sg)])
    lgpr_test = np.column_stack([tl, route(sl) + lane_shift * left(sl) + c + e_of(sl)])
    return gnss_map, gnss_test, lgpr_map, lgpr_test


def _sine_route(s):
    return np.column_stack([s, 6 * np.sin(s / 15.0)])


def _sine_tangent(s):
    d = np.column_stack([np.ones_like(s), 0.4 * np.cos(s / 15.0)])
    return d / np.hypot(d[:, 0], d[:, 1])[:, None]


def test_mre_recovers_clock_offsets_and_splits_a_constant_error_along_the_tangent():
    e_world = np.array([0.1, -0.2])
    paths = _scenario(_sine_route, _sine_tangent, lambda s: np.tile(e_world, (len(s), 1)), 0.37, -0.81)
    r = mean_relative_error(*paths)
    assert r.offset_map_s == pytest.approx(0.37, abs=1e-3)
    assert r.offset_test_s == pytest.approx(-0.81, abs=1e-3)
    assert r.n > 4000
    assert np.allclose(r.errors, -e_world, atol=1e-3)
    assert r.mean_error == pytest.approx(np.hypot(0.1, 0.2), abs=1e-3)
    # The split follows the local tangent of the curved GNSS test path.
    s = np.interp(r.scan_times, paths[3][:, 0], _drive(5.0, 1.5, 1.0, 126.0, 0.0, jitter=0.005)[1])
    u = _sine_tangent(s)
    assert np.allclose(r.along_track, -(u @ e_world), atol=2e-3)
    assert np.allclose(r.cross_track, -(u[:, 0] * e_world[1] - u[:, 1] * e_world[0]), atol=2e-3)
    assert np.ptp(r.cross_track) > 0.05  # it really varies with the heading


def test_mre_known_cross_and_along_track_error_on_a_straight_road():
    h = 30 * DEG
    u, n = np.array([np.cos(h), np.sin(h)]), np.array([-np.sin(h), np.cos(h)])
    error = 0.1 * n + 0.25 * u  # 10 cm left, 25 cm ahead

    def route(s):
        return np.outer(s, u) + [500.0, 200.0]

    paths = _scenario(route, lambda s: np.tile(u, (len(s), 1)), lambda s: np.tile(error, (len(s), 1)), -1.2, 0.6)
    r = mean_relative_error(*paths)
    assert (r.offset_map_s, r.offset_test_s) == pytest.approx((-1.2, 0.6), abs=1e-3)
    assert r.mean_cross_track == pytest.approx(0.1, abs=1e-3)
    assert r.mean_along_track == pytest.approx(0.25, abs=1e-3)
    assert r.mean_error == pytest.approx(np.hypot(0.1, 0.25), abs=1e-3)
    assert np.allclose(r.cross_track, -0.1, atol=1e-3)  # e = truth offset - LGPR offset


@pytest.mark.parametrize("alignment", ["per_run", "joint"])
def test_mre_relative_metric_cancels_a_different_lane(alignment):
    zero = lambda s: np.zeros((len(s), 2))  # noqa: E731
    paths = _scenario(_sine_route, _sine_tangent, zero, 0.2, 0.45, lane_shift=0.5)
    r = mean_relative_error(*paths, alignment=alignment)
    assert r.mean_error < 2e-3
    assert (r.offset_map_s, r.offset_test_s) == pytest.approx((0.2, 0.45), abs=2e-3)
