"""Causal localization along a run (thesis 6.3.1), alone and through the dual EKF (5.4.3), and the
synthetic world's rain property (rain degrades the correlation localizer, thesis 5.7.4)."""

import numpy as np
import pytest

from src.runtime.lgpr.correlation import localize_run, write_estimates_csv
from src.runtime.lgpr.fusion import Odometry
from src.runtime.lgpr.map import ArrayGeometry, LgprMap
from src.geometry.angles import angle_diff
from tests.helpers.lgpr_correlation_world import FakeRun, curved_path, offset, probe
from tests.helpers.paths import PACKED, default_data_ready

N_TARGET = 240


@pytest.fixture(scope="module")
def world():
    _s, x, y, yaw, roll, pitch = curved_path(length_m=45.0)
    tunnel = LgprMap(probe().frames(x, y, yaw, roll, pitch, date="2021-06-07", rng_seed=1), x, y, yaw, roll, pitch)
    # the target drive: 11 cm per sweep (~14 m/s), human lateral wander, its own roll/pitch
    st = 2.0 + 0.11 * np.arange(N_TARGET)
    ang = st / 60.0
    cx, cy = 457100.0 + 60.0 * np.sin(ang), 5430100.0 + 60.0 * (1 - np.cos(ang))
    wander = 0.15 * np.sin(st / 6.0)
    tx, ty = offset(cx, cy, ang, lateral=wander)
    tyaw = ang + np.gradient(wander, st)  # heading follows the wander
    troll, tpitch = 0.004 * np.cos(st / 2.0), 0.003 * np.sin(st / 4.0)
    g = ArrayGeometry()
    gps_x, gps_y = g.array_centre(tx, ty, tyaw)
    poses = {"frame_id": np.arange(N_TARGET), "timestamp": 1000.0 + np.arange(N_TARGET) / 126.0,
             "lgpr_utm_x": gps_x + 0.8, "lgpr_utm_y": gps_y - 0.6, "lgpr_yaw": tyaw + 0.01}
    truth = np.stack([tx, ty, tyaw], axis=1)

    def run(weather, severity, date, seed):
        frames = probe().frames(tx, ty, tyaw, troll, tpitch, weather=weather, severity=severity, date=date,
                                rng_seed=seed)
        return FakeRun(frames.astype(np.float32), poses)

    return tunnel, truth, {"clear": run("clear", 0.0, "2021-07-19", 2), "rain": run("rain", 0.7, "2021-04-12", 3)}


def _odometry(truth, t_frames, seed=0):
    """Wheel encoders (1 cm steps) and IMU at 100 Hz along the true drive, as GROUNDED records them."""
    rng = np.random.default_rng(seed)
    dist = np.r_[0.0, np.cumsum(np.hypot(*np.diff(truth[:, :2], axis=0).T))]
    t = np.arange(t_frames[0] - 0.3, t_frames[-1], 0.01)
    d = np.interp(t, t_frames, dist, left=np.nan)
    d = np.where(np.isnan(d), (t - t_frames[0]) * 13.86, d)  # rolling in before the first sweep
    yaw = np.interp(t, t_frames, np.unwrap(truth[:, 2]))
    return Odometry(t, np.floor(d / 0.01) * 0.01, t, np.gradient(yaw, t) + rng.normal(0, 0.003, t.size),
                    yaw + rng.normal(0, 0.003, t.size))


def _errors(est, truth):
    return np.hypot(est["x"] - truth[:, 0], est["y"] - truth[:, 1]), np.abs(angle_diff(est["yaw"], truth[:, 2]))


def test_clear_run_is_accurate_and_rain_is_at_least_1_5x_worse(world):
    """The synthetic world's measured property: the correlation localizer's error in rain >= 1.5x its clear error."""
    tunnel, truth, runs = world
    est = {w: localize_run(tunnel, r) for w, r in runs.items()}
    err = {w: _errors(e, truth) for w, e in est.items()}
    assert est["clear"]["ok"].mean() > 0.95
    assert err["clear"][0].mean() < 0.08
    # yaw from many sweeps (course of the fixes + smoothed sweep yaws), once the 0.75 s yaw-rate
    # window has filled; one sweep alone sees yaw only to ~2 deg (test_lgpr_correlation.py)
    assert np.sqrt(np.mean(err["clear"][1][63:] ** 2)) < np.radians(0.5)
    assert np.sqrt(np.mean(err["clear"][1] ** 2)) < np.radians(0.6)
    assert err["rain"][0].mean() >= 1.5 * err["clear"][0].mean()
    assert np.median(est["rain"]["correlation"]) < np.median(est["clear"]["correlation"]) - 0.2
    assert est["clear"]["prior"][0] == "gps" and np.all(est["clear"]["prior"][1:] == "track")


def test_fixes_through_the_dual_ekf(world):
    """fusion: ekf (5.4.3): every fix goes through the global EKF, the estimate is its pose; on the
    clear run it stays as accurate as the fixes alone and its yaw follows the IMU."""
    tunnel, truth, runs = world
    odo = _odometry(truth, runs["clear"].poses["timestamp"])
    plain = localize_run(tunnel, runs["clear"])
    fused = localize_run(tunnel, runs["clear"], {"fusion": "ekf"}, odometry=odo)
    (e_plain, y_plain), (e_fused, y_fused) = _errors(plain, truth), _errors(fused, truth)
    assert fused["ok"].mean() > 0.95 and fused["prior"][0] == "gps"
    assert e_fused.mean() < 0.08 and e_fused.mean() < 1.3 * e_plain.mean()
    assert np.sqrt(np.mean(y_fused ** 2)) < np.radians(0.5)
    assert np.abs(fused["x"] - plain["x"]).max() > 1e-3  # the estimates are the filter's, not the fixes
    with pytest.raises(ValueError, match="odometry"):
        localize_run(tunnel, runs["clear"], {"fusion": "ekf"})


def test_estimates_are_causal(world):
    """The estimate of sweep i depends only on sweeps up to i: a truncated run gives the same."""
    tunnel, _truth, runs = world
    full = localize_run(tunnel, runs["clear"], {"max_frames": 80})
    r = runs["clear"]
    short = FakeRun(r.frames()[:60], {k: v[:60] for k, v in r.poses.items()})
    part = localize_run(tunnel, short)
    assert np.array_equal(full["x"][:60], part["x"]) and np.array_equal(full["yaw"][:60], part["yaw"])


def test_run_needs_the_units_gps_columns(world):
    tunnel, _, runs = world
    poses = {k: v for k, v in runs["clear"].poses.items() if k != "lgpr_yaw"}
    with pytest.raises(ValueError, match="lgpr_yaw"):
        localize_run(tunnel, FakeRun(runs["clear"].frames(), poses))


@pytest.mark.slow
@pytest.mark.skipif(not default_data_ready("run_0001", "run_0002"), reason="default synthetic dataset not packed (run `make data`)")
def test_on_the_packed_default_dataset(tmp_path):
    from src.data.grounded.csvio import read_table
    from src.data.grounded.packer import open_packed

    target = open_packed(PACKED / "run_0002")
    est = localize_run(open_packed(PACKED / "run_0001"), target, {"max_frames": 100})
    p = target.poses
    err = np.hypot(est["x"] - p["x"][:100], est["y"] - p["y"][:100])
    assert est["ok"].all() and err.mean() < 0.1
    path = tmp_path / "run_0002.csv"
    write_estimates_csv(est, path)
    table = read_table(path, ("timestamp", "x", "y", "yaw"))
    assert np.allclose(table["x"], est["x"], atol=1e-5)
