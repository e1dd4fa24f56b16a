"""Window geometry and labels with known answers (thesis 5.6.1-5.6.2; src/runtime/lgpr/windows.py)."""

import numpy as np
import pytest

from src.runtime.lgpr.windows import (
    MapTrack,
    WindowGeometry,
    array_to_vehicle,
    build_inputs,
    decode_poses,
    vehicle_to_array,
    window_labels,
)
from tests.helpers.lgprnet import straight_track

GEOM = WindowGeometry(n_window=9, length_m=3.5, rot_range_rad=0.05)


def track():
    frames, poses = straight_track()
    return MapTrack(frames, poses)  # array poses = these poses: a straight line x in [0, 10] m


def labels_at(t, s_centre, target):
    idx, valid = t.window_indices(np.array([s_centre]), GEOM)
    assert valid[0]
    return window_labels(t, idx, np.array([target], dtype=float), GEOM)


def test_window_frames_linearly_spaced():
    t = track()
    idx, valid = t.window_indices(np.array([5.0]), GEOM)
    assert valid[0] and idx.shape == (1, 9)
    np.testing.assert_allclose(t.s[idx[0]], np.linspace(3.25, 6.75, 9), atol=0.026)


@pytest.mark.parametrize("x, lon", [(5.0, 0.5), (3.25, 0.0), (6.75, 1.0), (4.125, 0.25)])
def test_longitudinal_label(x, lon):
    y, inside, scale = labels_at(track(), 5.0, (x, 0.0, 0.0))
    assert y[0, 0] == pytest.approx(lon, abs=0.01) and inside[0]
    assert scale[0, 0] == pytest.approx(3.5, abs=0.05)


@pytest.mark.parametrize("d, lat", [(0.0, 0.5), (0.38, 0.75), (-0.38, 0.25), (0.76, 1.0), (-0.76, 0.0)])
def test_lateral_overlap_mapping(d, lat):
    y, _, _ = labels_at(track(), 5.0, (5.0, d, 0.0))  # +y is left (REP-103)
    assert y[0, 1] == pytest.approx(lat, abs=1e-3)


@pytest.mark.parametrize("dyaw, rot", [(0.0, 0.5), (0.025, 0.75), (-0.05, 0.0), (0.2, 1.0)])
def test_rotation_normalisation(dyaw, rot):
    y, _, _ = labels_at(track(), 5.0, (5.0, 0.0, dyaw))
    assert y[0, 2] == pytest.approx(rot, abs=1e-6)


def test_rotation_wraps_around_pi():
    frames, poses = straight_track()
    poses[:, 2] = np.pi - 1e-3  # track heading ~ +pi (driving -x) ...
    poses[:, 0] = -poses[:, 0]
    t = MapTrack(frames, poses)
    y, _, _ = labels_at(t, 5.0, (-5.0, 0.0, -np.pi + 0.024))  # ... target heading just across the seam
    assert y[0, 2] == pytest.approx(0.75, abs=1e-3)


def test_outside_window_is_flagged():
    t = track()
    _, inside, _ = labels_at(t, 5.0, (7.5, 0.0, 0.0))
    assert not inside[0]
    _, inside, _ = labels_at(t, 5.0, (5.0, 1.0, 0.0))  # less than 50 % lateral overlap
    assert not inside[0]


def test_window_past_map_end_invalid():
    t = track()
    _, valid = t.window_indices(np.array([1.0, 5.0, 9.5]), GEOM)
    assert valid.tolist() == [False, True, False]


def test_decode_inverts_labels():
    t = track()
    target = np.array([[4.4, -0.21, 0.013]])
    idx, _ = t.window_indices(np.array([5.3]), GEOM)
    y, _, _ = window_labels(t, idx, target, GEOM)
    np.testing.assert_allclose(decode_poses(t, idx, y, GEOM), target, atol=1e-5)


def test_vehicle_array_offset():
    v = np.array([10.0, 5.0, np.pi / 2])
    a = vehicle_to_array(v)
    np.testing.assert_allclose(a, [10.0, 3.9, np.pi / 2], atol=1e-12)  # 1.10 m behind the rear axle
    np.testing.assert_allclose(array_to_vehicle(a), v, atol=1e-12)


def test_build_inputs_order_and_scale():
    t = track()
    idx, _ = t.window_indices(np.array([5.0]), GEOM)
    target = np.full((1, 11, 369), 64, dtype=np.int8)
    x = build_inputs(t, idx, target, GEOM)
    assert x.shape == (1, 10, 11, 369) and x.dtype == np.float32
    np.testing.assert_allclose(x[0, :9], t.frames[idx[0]] * GEOM.input_scale)
    np.testing.assert_allclose(x[0, 9], 2.0)
    with pytest.raises(ValueError, match="target frames"):
        build_inputs(t, idx, np.zeros((1, 369, 11)), GEOM)
