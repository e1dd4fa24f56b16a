"""The map tunnel and its 5-DOF interpolation (thesis 5.4.2, src/runtime/lgpr/map.py)."""

import numpy as np
import pytest

from src.runtime.lgpr.correlation import _Scorer, correlation
from src.runtime.lgpr.map import ArrayGeometry, LgprMap
from tests.helpers.lgpr_correlation_world import curved_path, offset, probe


@pytest.fixture(scope="module")
def scene():
    _s, x, y, yaw, roll, pitch = curved_path()
    frames = probe().frames(x, y, yaw, roll, pitch, date="2021-06-07", rng_seed=1)
    return LgprMap(frames, x, y, yaw, roll, pitch), frames, (x, y, yaw, roll, pitch)


def test_interpolation_at_a_mapped_pose_reproduces_the_map_frame(scene):
    m, frames, (x, y, yaw, roll, pitch) = scene
    for j in (3, 120, 250, 396):
        b, mask = m.interpolate(x[j], y[j], yaw[j], roll[j], pitch[j])
        assert mask.all()
        assert np.abs(b - frames[j]).max() < 0.5  # int8 counts: float round-off only


def test_interpolation_is_bilinear_between_sweeps_and_channels():
    n, d = 5, 369
    rng = np.random.default_rng(0)
    f = rng.normal(size=(n, 11, d)).astype(np.float32)
    x = 100.0 + 0.1 * np.arange(n)
    m = LgprMap(f, x, np.zeros(n), np.zeros(n))
    half_channel = m.geometry.channel_pitch_m / 2
    b, mask = m.interpolate(x[1] + 0.05, half_channel, 0.0)  # half-way along and across
    expect = 0.25 * (f[1, :-1] + f[1, 1:] + f[2, :-1] + f[2, 1:])
    assert mask[:-1].all() and not mask[-1]  # the leftmost channel is now beyond the tunnel
    assert np.allclose(b[:-1], expect, atol=1e-5)


@pytest.mark.parametrize("k", range(11))
def test_overlap_counts_channels_displaced_by_k_spacings(scene, k):
    m, _, (x, y, yaw, roll, pitch) = scene
    j = 200
    for sign in (1, -1):
        px, py = offset(x[j], y[j], yaw[j], lateral=sign * k * m.geometry.channel_pitch_m)
        _, mask = m.interpolate(px, py, yaw[j], roll[j], pitch[j])
        assert mask.sum() == 11 - k
        # channel 0 is on the right: moving left (+) loses the leftmost channels of the live array
        lost = np.flatnonzero(~mask)
        assert np.all(lost >= 11 - k) if sign > 0 else np.all(lost < k)
        px, py = offset(x[j], y[j], yaw[j], lateral=sign * (k + 0.5) * m.geometry.channel_pitch_m)
        assert m.interpolate(px, py, yaw[j], roll[j], pitch[j])[1].sum() == max(10 - k, 0)


def test_footprints_before_or_after_the_tunnel_do_not_overlap(scene):
    m, _, (x, y, yaw, *_ ) = scene
    px, py = offset(x[0], y[0], yaw[0], along=-0.5)
    assert not m.interpolate(px, py, yaw[0])[1].any()
    px, py = offset(x[-1], y[-1], yaw[-1], along=1.5)
    assert not m.interpolate(px, py, yaw[-1])[1].any()


def test_pitch_shifts_every_channel_in_depth_as_the_radar_model_does():
    n = 4
    rng = np.random.default_rng(1)
    f = rng.normal(size=(n, 11, 369)).astype(np.float32)
    x = 100.0 + 0.1 * np.arange(n)
    m = LgprMap(f, x, np.zeros(n), np.zeros(n))
    pitch = np.radians(2.0)
    b, _mask = m.interpolate(x[1], 0.0, 0.0, 0.0, pitch)
    g = ArrayGeometry()
    _, _, dh = g.channel_points(x[1], 0.0, 0.0, 0.0, pitch)
    bins = dh * g.bins_per_metre_height  # the array rises ~3.8 cm -> returns ~1.9 bins later
    assert np.allclose(bins, bins[0]) and 1.7 < bins[0] < 2.1
    # the footprint also moves ~1 mm along-track under pitch: compare where that does not matter
    lags = np.arange(-4, 5)
    best = [lags[np.argmax([np.dot(b[c, 10:-10], np.roll(f[1, c], k)[10:-10]) for k in lags])] for c in range(11)]
    assert np.all(np.array(best) == 2)


def test_fast_scorer_matches_the_reference_correlation(scene):
    m, _, (x, y, yaw, _roll, _pitch) = scene
    rng = np.random.default_rng(3)
    j = 180
    live = probe().frames(*offset(x[j], y[j], yaw[j], 0.03, 0.2), yaw[j] + 0.02, 0.01, -0.005,
                          date="2021-07-19", rng_seed=2)[0]
    jr = int(m.nearest(*m.geometry.array_centre(x[j], y[j], yaw[j])))
    lo, hi = m.arc_window(jr, 3.5, 3.5)
    scorer = _Scorer(m, live, lo, hi, 4, jr)
    n = 40
    px, py = offset(x[j], y[j], yaw[j], rng.uniform(-1.5, 1.5, n), rng.uniform(-1.0, 1.0, n))
    pyaw, pr, pp = yaw[j] + rng.uniform(-0.05, 0.05, n), rng.uniform(-0.02, 0.02, n), rng.uniform(-0.02, 0.02, n)
    fast, u = scorer.score(px, py, pyaw, pr, pp, 1)
    for i in range(n):
        b, mask = m.interpolate(px[i], py[i], pyaw[i], pr[i], pp[i])
        assert u[i] == mask.sum()
        assert abs(fast[i] - correlation(live, b, mask)) < 0.02


def test_bad_maps_raise_clear_errors():
    f = np.zeros((3, 11, 369))
    with pytest.raises(ValueError, match="shape"):
        LgprMap(np.zeros((3, 369, 11)), np.arange(3.0), np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match="NaN"):
        LgprMap(f, [0.0, np.nan, 2.0], np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match="values for 3 frames"):
        LgprMap(f, np.arange(2.0), np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match="moved less"):
        LgprMap(f, np.zeros(3), np.zeros(3), np.zeros(3))


def test_stopped_vehicle_sweeps_are_thinned():
    x = np.r_[0.0, 0.1, 0.1, 0.1, 0.2]
    m = LgprMap(np.ones((5, 11, 369)), x, np.zeros(5), np.zeros(5))
    assert len(m) == 3 and list(m.source_index) == [0, 1, 4]
