"""Eq. 5.1 and the adaptive particle-swarm localizer against known answers (thesis 5.4.2)."""

from pathlib import Path

import numpy as np
import pytest
import yaml

from src.runtime.lgpr.correlation import (
    NO_FIX,
    OK,
    CorrelationConfig,
    CorrelationLocalizer,
    correlation,
)
from src.runtime.lgpr.map import LgprMap
from tests.helpers.lgpr_correlation_world import curved_path, offset, probe

CONFIG = Path(__file__).resolve().parents[2] / "configs" / "estimator" / "lgpr_correlation.yaml"


@pytest.fixture(scope="module")
def scene():
    _s, x, y, yaw, roll, pitch = curved_path()
    frames = probe().frames(x, y, yaw, roll, pitch, date="2021-06-07", rng_seed=1)
    return LgprMap(frames, x, y, yaw, roll, pitch), (x, y, yaw, roll, pitch)


def test_eq_5_1():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(11, 369))
    assert correlation(a, a) == pytest.approx(1.0)
    assert correlation(a, -3 * a) == pytest.approx(-1.0)
    assert correlation(a, 5 * a + 0.0) == pytest.approx(1.0)
    b = a.copy()
    b[:4] = rng.normal(size=(4, 369))
    mask = np.arange(11) >= 4
    assert correlation(a, b, mask) == pytest.approx(1.0)
    assert correlation(a, b) < 0.9
    assert correlation(np.zeros((11, 369)), a) == 0.0


def test_known_offset_pose_is_recovered(scene):
    """Live sweeps (another day) at +0.4 m lateral, -0.7 m longitudinal, +2 deg yaw, with roll and
    pitch, searched from the mapped pose: the wide level must find the offset."""
    m, (x, y, yaw, _roll, _pitch) = scene
    loc = CorrelationLocalizer(m)
    idx = np.arange(60, 340, 20)
    tx, ty = offset(x[idx], y[idx], yaw[idx], along=-0.7, lateral=0.4)
    tyaw = yaw[idx] + np.radians(2.0)
    live = probe().frames(tx, ty, tyaw, np.radians(0.5), np.radians(-0.3), date="2021-07-19", rng_seed=2)
    err, arr_err, yaw_err = [], [], []
    g = m.geometry
    for n, i in enumerate(idx):
        fix = loc.localize(live[n], (x[i], y[i], yaw[i]), levels=["wide"])
        assert fix.status == OK and fix.correlation > 0.8
        assert fix.overlap == 8  # 0.4 m = 2.9 channel spacings: three channels fall off the tunnel
        err.append(np.hypot(fix.x - tx[n], fix.y - ty[n]))
        found, true = g.array_centre(fix.x, fix.y, fix.yaw), g.array_centre(tx[n], ty[n], tyaw[n])
        arr_err.append(np.hypot(found[0] - true[0], found[1] - true[1]))
        yaw_err.append(np.degrees(fix.yaw - tyaw[n]))
    assert np.median(arr_err) < 0.04 and max(arr_err) < 0.08  # where the array is: what the sweep measures
    assert np.median(err) < 0.06  # the vehicle origin, 1.1 m ahead, also carries the yaw error
    assert max(err) < 0.15
    # one sweep barely sees yaw (edge channels move 1.3 cm per degree, r changes by < 0.01 over
    # +-2 deg): per sweep it is found only to ~2 deg; the causal run's yaw (many sweeps) is tested
    # to < 0.5 deg in test_lgpr_correlation_run.py
    assert abs(np.median(yaw_err)) < 2.0


def test_tracking_mode_is_cheap_and_accurate_near_the_prior(scene):
    m, (x, y, yaw, roll, pitch) = scene
    loc = CorrelationLocalizer(m)
    idx = np.arange(50, 350, 30)
    tx, ty = offset(x[idx], y[idx], yaw[idx], along=0.02, lateral=0.15)
    live = probe().frames(tx, ty, yaw[idx], roll[idx], pitch[idx], date="2021-07-19", rng_seed=4)
    for n in range(idx.size):
        prior_x, prior_y = offset(tx[n], ty[n], yaw[idx[n]], along=0.08, lateral=-0.06)
        fix = loc.localize(live[n], (prior_x, prior_y, yaw[idx[n]]))
        assert fix.ok and fix.level == "tracking"
        g = m.geometry
        found = g.array_centre(fix.x, fix.y, fix.yaw)
        true = g.array_centre(tx[n], ty[n], yaw[idx[n]])
        assert np.hypot(found[0] - true[0], found[1] - true[1]) < 0.05
        # the vehicle origin is 1.1 m ahead of the array: a 1 deg yaw error moves it 2 cm more
        assert np.hypot(fix.x - tx[n], fix.y - ty[n]) < 0.08
        assert fix.evaluations < 250


def test_no_fix_far_outside_the_map(scene):
    m, (x, y, yaw, *_ ) = scene
    live = probe().frames(x[100], y[100], yaw[100], date="2021-07-19", rng_seed=5)[0]
    fix = CorrelationLocalizer(m).localize(live, (x[100] + 50.0, y[100] - 40.0, yaw[100]))
    assert fix.status == NO_FIX and "from the map" in fix.reason and fix.evaluations == 0
    px, py = offset(x[0], y[0], yaw[0], along=-6.0)  # before the start of the tunnel
    fix = CorrelationLocalizer(m).localize(live, (px, py, yaw[0]))
    assert fix.status == NO_FIX


def test_no_fix_when_the_ground_does_not_match(scene):
    """A sweep of ground the map never saw (2 km away) correlates poorly everywhere."""
    m, (x, y, yaw, *_ ) = scene
    loc = CorrelationLocalizer(m)
    elsewhere = probe().frames(x[100:106] + 2000.0, y[100:106], yaw[100:106], date="2021-07-19", rng_seed=6)
    for n, i in enumerate(range(100, 106)):
        fix = loc.localize(elsewhere[n], (x[i], y[i], yaw[i]))
        assert fix.status == NO_FIX and "correlation" in fix.reason
        assert fix.evaluations > 600  # it escalated to the wide search before giving up


def test_no_fix_with_too_little_overlap(scene):
    m, (x, y, yaw, *_ ) = scene
    j = 200
    px, py = offset(x[j], y[j], yaw[j], lateral=10.6 * m.geometry.channel_pitch_m)
    live = probe().frames(px, py, yaw[j], date="2021-07-19", rng_seed=7)[0]
    fix = CorrelationLocalizer(m).localize(live, (px, py, yaw[j]), levels=["tracking"])
    assert fix.status == NO_FIX


def test_bad_input_is_no_fix_not_an_exception(scene):
    m, (x, y, yaw, *_ ) = scene
    loc = CorrelationLocalizer(m)
    assert "shape" in loc.localize(np.zeros((369, 11)), (x[5], y[5], yaw[5])).reason
    assert "finite" in loc.localize(np.ones((11, 369)), (np.nan, y[5], yaw[5])).reason
    assert "empty" in loc.localize(np.zeros((11, 369)), (x[5], y[5], yaw[5])).reason


def test_config_file_holds_the_defaults():
    raw = yaml.safe_load(CONFIG.read_text())
    from src.runtime.lgpr.correlation import RunConfig, split_config

    loc, run = split_config(raw)
    assert loc == CorrelationConfig() and run == RunConfig()
    with pytest.raises(ValueError, match="unknown"):
        CorrelationConfig.from_dict({"particles": 3})
