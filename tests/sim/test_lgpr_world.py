"""Measured properties of the synthetic LGPR world (thesis 5.4, 6.4), with Eq. 5.1 on .gmr frames."""

import numpy as np
import pytest

from src.sim.lgpr.properties import WorldProbe, frame_correlation, random_poses, undo_stretch
from src.sim.lgpr.radar import channel_offsets, depth_axis

N = 160  # poses per measurement: medians are stable to ~0.01 at this size


@pytest.fixture(scope="module")
def probe():
    return WorldProbe(seed=0)


@pytest.fixture(scope="module")
def poses():
    return random_poses(N, seed=11)


@pytest.fixture(scope="module")
def clear_a(probe, poses):
    x, y, yaw = poses
    return probe.frames(x, y, yaw, date="2021-06-07", rng_seed=1)


def _offset(poses, lateral=0.0, longitudinal=0.0):
    x, y, yaw = poses
    c, s = np.cos(yaw), np.sin(yaw)
    return x + c * longitudinal - s * lateral, y + s * longitudinal + c * lateral, yaw


def test_same_pose_same_weather_other_day(probe, poses, clear_a):
    b = probe.frames(*poses, date="2021-07-19", rng_seed=2)
    assert np.median(frame_correlation(clear_a, b)) >= 0.8


@pytest.mark.parametrize("lateral, longitudinal", [(0.3, 0.0), (0.0, 0.3), (-0.3, 0.0), (0.0, -0.3)])
def test_30cm_offset_decorrelates(probe, poses, clear_a, lateral, longitudinal):
    b = probe.frames(*_offset(poses, lateral, longitudinal), date="2021-07-19", rng_seed=3)
    assert np.median(frame_correlation(clear_a, b)) <= 0.5


@pytest.mark.parametrize("lateral, longitudinal", [(2.0, 0.0), (0.0, 2.0), (1.5, 1.5), (0.0, 5.0)])
def test_poses_2m_apart_do_not_correlate(probe, poses, clear_a, lateral, longitudinal):
    b = probe.frames(*_offset(poses, lateral, longitudinal), date="2021-07-19", rng_seed=4)
    assert np.median(frame_correlation(clear_a, b)) <= 0.3


@pytest.mark.parametrize("lateral, longitudinal", [(0.05, 0.0), (0.0, 0.05)])
def test_continuity_at_5cm(probe, poses, clear_a, lateral, longitudinal):
    b = probe.frames(*_offset(poses, lateral, longitudinal), date="2021-06-07", rng_seed=5)
    assert np.median(frame_correlation(clear_a, b)) >= 0.8


def test_correlation_decreases_with_distance(probe, poses, clear_a):
    med = [np.median(frame_correlation(clear_a, probe.frames(*_offset(poses, 0.0, d), rng_seed=6)))
           for d in (0.0, 0.1, 0.2, 0.4, 1.0)]
    assert all(a > b for a, b in zip(med, med[1:]))


def test_no_aliasing_between_distant_places(probe):
    x, y, yaw = random_poses(360, seed=21, extent_m=20000.0)
    f = probe.frames(x, y, yaw, rng_seed=7).reshape(360, -1)
    f /= np.linalg.norm(f, axis=1, keepdims=True)
    gram = f @ f.T
    pairs = gram[np.triu_indices(360, k=1)]  # 64,620 pairs of places kilometres apart
    assert np.percentile(pairs, 99) <= 0.4
    assert abs(np.median(pairs)) < 0.05


def test_rain_stretches_depth_and_undoing_restores(probe, poses, clear_a):
    ground = probe.ground("rain", 0.7)
    assert 1.03 < ground.stretch < 1.1
    rain = probe.frames(*poses, weather="rain", severity=0.7, date="2021-04-12", rng_seed=8)
    r_rain = np.median(frame_correlation(clear_a, rain))
    r_restored = np.median(frame_correlation(clear_a, undo_stretch(rain, ground.stretch)))
    assert r_rain < 0.6
    assert r_restored >= 0.75
    # heavier rain stretches more and correlates less
    heavy = probe.frames(*poses, weather="rain", severity=1.0, date="2021-04-12", rng_seed=8)
    assert np.median(frame_correlation(clear_a, heavy)) < r_rain


def test_rain_frames_are_stretched_not_shifted(probe, poses, clear_a):
    """The best per-frame stretch factor found by search is the physical one."""
    stretch = probe.ground("rain", 1.0).stretch
    rain = probe.frames(*poses, weather="rain", severity=1.0, date="2021-04-12", rng_seed=9)
    grid = np.linspace(1.0, 1.15, 31)
    scores = [np.median(frame_correlation(clear_a, undo_stretch(rain, s))) for s in grid]
    assert abs(grid[int(np.argmax(scores))] - stretch) <= 0.011


def test_snow_lowers_correlation_like_noise(probe, poses, clear_a):
    clear_b = probe.frames(*poses, date="2021-07-19", rng_seed=10)
    snow = probe.frames(*poses, weather="snow", severity=0.8, date="2021-01-11", rng_seed=10)
    r_clear = np.median(frame_correlation(clear_a, clear_b))
    r_snow = np.median(frame_correlation(clear_a, snow))
    assert r_snow < r_clear - 0.03
    assert r_snow > 0.6  # snow blurs but does not destroy the match (thesis 5.7.3)
    assert probe.ground("snow", 0.8).stretch == 1.0


def test_frames_are_int8_with_realistic_clipping(probe, poses):
    raw = probe.frames(*poses, kind="gpr").astype(np.int64)
    gmr = probe.frames(*poses)
    for f in (raw, gmr):
        assert f.shape == (N, 11, 369)
        assert f.min() >= -128 and f.max() <= 127
        assert np.all(f == np.round(f))
    clipped = np.mean((raw == 127) | (raw == -128))
    assert 0.0 < clipped < 0.02
    assert 15.0 < gmr.std() < 45.0


def test_roll_shifts_each_channel_depth_by_its_height(probe):
    """A 4 degree roll raises the left channels and lowers the right ones: their returns arrive
    later/earlier by dh / sqrt(eps) in nominal depth (thesis 5.4.2: roll and pitch matter)."""
    x, y, yaw = random_poses(40, seed=31)
    roll = np.radians(4.0)
    g, day = probe.ground(), probe.day("2021-06-07")
    rng = np.random.default_rng(0)
    z = np.zeros_like(x)
    _, flat = probe.radar.render(probe.subsurface, x, y, yaw, z, z, g, day, rng, return_float=True)
    # the footprints move by < 1 cm under roll; compare the depth shift of each channel
    _, rolled = probe.radar.render(probe.subsurface, x, y, yaw, z + roll, z, g, day, rng, return_float=True)
    ax = depth_axis()
    lags = np.arange(-8, 9)
    measured = []
    for c in range(11):
        a, b = flat[:, c, 20:-20], rolled[:, c, 20:-20]
        score = [np.sum(a[:, 8:-8] * np.roll(b, -k, axis=1)[:, 8:-8]) for k in lags]
        k = int(np.argmax(score))
        y0, y1, y2 = score[k - 1], score[k], score[k + 1]
        measured.append(lags[k] + 0.5 * (y0 - y2) / (y0 - 2 * y1 + y2))
    expected = channel_offsets() * np.sin(roll) / np.sqrt(ax["permittivity"]) / ax["dz_m"]
    assert np.all(np.diff(measured) > 0)  # monotonic across the array
    assert np.allclose(measured, expected, atol=0.35)
    assert measured[0] < -1.5 and measured[-1] > 1.5


def test_pitch_shifts_all_channels_together(probe):
    x, y, yaw = random_poses(20, seed=32)
    g, day = probe.ground(), probe.day("2021-06-07")
    z = np.zeros_like(x)
    fx0, fy0, dh0 = probe.radar.channel_geometry(x, y, yaw, z, z)
    _, _, dh = probe.radar.channel_geometry(x, y, yaw, z, z + np.radians(2.0))
    assert np.allclose(dh, dh[:, :1], atol=1e-9)  # same height change on every channel
    assert np.all(dh > 0.03)  # nose down lifts the rear-mounted array by ~1.1 m * sin(2 deg)
    assert np.allclose(dh0, 0.0)


def test_calibration_removes_per_channel_bias(probe, poses):
    raw = probe.frames(*poses, kind="gpr", date="2021-02-02")
    gmr = probe.frames(*poses, date="2021-02-02")
    raw_mean = raw.mean(axis=(0, 2))
    gmr_mean = gmr.mean(axis=(0, 2))
    assert np.ptp(raw_mean) > 5.0  # channels carry different biases in .gpr
    assert np.all(np.abs(gmr_mean) < 1.5)  # and .gmr is mean-centred (thesis 6.5.4)
    # the bias and the calibration mean drift from day to day
    other = probe.frames(*poses, kind="gpr", date="2021-02-05")
    assert np.max(np.abs(other.mean(axis=(0, 2)) - raw_mean)) > 2.0


def test_amplitude_decays_with_depth_and_deep_bins_are_noisy(probe, poses, clear_a):
    clean = probe.frames(*poses, date="2021-07-19", rng_seed=12)
    top, bottom = clear_a[:, :, 20:120], clear_a[:, :, 270:]
    assert top.std() > 1.5 * bottom.std()
    # frame-to-frame agreement (signal) is much higher near the surface than at the bottom
    assert np.median(frame_correlation(top, clean[:, :, 20:120])) > np.median(
        frame_correlation(bottom, clean[:, :, 270:])) + 0.1


def test_depth_axis_documents_the_window():
    ax = depth_axis()
    assert ax["depth_m"].shape == (369,)
    assert ax["depth_m"][0] == 0.0 and 2.9 < ax["depth_m"][-1] < 3.0
    assert 45.0 < ax["window_ns"] < 55.0
    assert 100.0 <= ax["wavelet_center_mhz"] <= 400.0
    assert np.isclose(ax["time_ns"][1] - ax["time_ns"][0], ax["dt_ns"])


def test_world_is_deterministic_and_shared(probe):
    x, y, yaw = random_poses(8, seed=41)
    a = WorldProbe(seed=0).frames(x, y, yaw, rng_seed=3)
    b = probe.frames(x, y, yaw, rng_seed=3)
    other_world = WorldProbe(seed=1).frames(x, y, yaw, rng_seed=3)
    assert np.array_equal(a, b)
    assert np.median(frame_correlation(a, other_world)) < 0.3


def test_synthetic_bscan_for_plots(probe):
    from src.sim.lgpr.properties import synthetic_bscan

    b = synthetic_bscan(probe, length_m=6.0, step_m=0.05)
    assert b["image"].shape == (369, 120)
    assert b["distance_m"].shape == (120,) and b["depth_m"].shape == (369,)
    # neighbouring traces 5 cm apart are coherent, traces metres apart are not
    img = b["image"]
    near = np.median([np.corrcoef(img[:, i], img[:, i + 1])[0, 1] for i in range(0, 119, 7)])
    far = np.median([abs(np.corrcoef(img[:, i], img[:, i + 60])[0, 1]) for i in range(0, 59, 7)])
    assert near > 0.7 and far < 0.35
