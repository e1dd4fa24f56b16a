"""BEV projection (thesis 4.3.2): painting, grid convention, mean/min/median per cell, multi-resolution
choice, accumulation across poses, a real SemanticKITTI scan, and bad input."""

import numpy as np
import pytest

from src.runtime.maplite2.bev.aggregate import COLOUR_BINS
from src.runtime.maplite2.bev.projection import (BevAccumulator, BevGridSpec, CameraModel, cell_centers, paint_points,
                                        pose_matrix, project_bev)
from tests.helpers.paths import SEMANTICKITTI, need

# camera axes (x right, y down, z forward) in the vehicle frame (x forward, y left, z up)
R_FORWARD = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def camera(yaw: float = 0.0, fx: float = 100.0, name: str = "cam") -> CameraModel:
    t = np.eye(4)
    c, s = np.cos(yaw), np.sin(yaw)
    t[:3, :3] = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ R_FORWARD
    t[:3, 3] = (1.0, 0.0, 1.5)
    return CameraModel(np.array([[fx, 0, 50.0], [0, fx, 40.0], [0, 0, 1]]), t, 100, 80, name=name)


def rgb_image(seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (80, 100, 3), dtype=np.uint8)


def test_painting_a_point_takes_the_pixel_it_projects_to():
    cam, img = camera(), rgb_image()
    # vehicle (11, -1, 1) -> camera (x=1, y=0.5, z=10) -> pixel u = 50 + 10, v = 40 + 5
    pts = np.array([[11.0, -1.0, 1.0], [11.0, 0.0, 1.5], [-5.0, 0.0, 1.5], [1.5, 30.0, 1.5]])
    rgb = paint_points(pts, [(img, cam)])
    assert rgb.dtype == np.float32 and rgb.shape == (4, 3)
    np.testing.assert_array_equal(rgb[0], img[45, 60])
    np.testing.assert_array_equal(rgb[1], img[40, 50])       # on the optical axis: the principal point
    assert np.isnan(rgb[2]).all() and np.isnan(rgb[3]).all()  # behind the camera; outside the image


def test_painting_prefers_the_most_central_camera():
    a, b = camera(0.0, name="front"), camera(np.deg2rad(20), name="front-left")
    ia, ib = np.zeros((80, 100, 3), np.uint8), np.full((80, 100, 3), 255, np.uint8)
    pts = np.array([[21.0, 0.5, 1.5],                        # near a's axis
                    [1.0 + 20 * np.cos(np.deg2rad(20)), 20 * np.sin(np.deg2rad(20)), 1.5]])   # on b's axis
    rgb = paint_points(pts, [(ia, a), (ib, b)])
    np.testing.assert_array_equal(rgb[0], 0)
    np.testing.assert_array_equal(rgb[1], 255)


def test_camera_distortion_is_applied():
    cam = camera()
    bent = CameraModel(cam.K, cam.T_vehicle_camera, 100, 80, distortion=[0.5, 0, 0, 0])
    p = np.array([[11.0, -2.0, 1.5]])                         # x_n = 0.2, r^2 = 0.04 -> x_d = 0.2 * 1.02
    (u, v), = bent.project(p)[0]
    assert u == pytest.approx(50 + 100 * 0.2 * 1.02) and v == pytest.approx(40)


def test_the_accumulator_paints_each_scan_once_on_arrival():
    cam = camera()
    img = np.zeros((80, 100, 3), np.uint8)
    img[:] = (10, 200, 30)
    acc = BevAccumulator(BevGridSpec.square(12.8), n_scans=2)
    pts = np.array([[5.05, 0.3, 0.0], [-4.0, 0.3, 0.0]])         # ahead of the camera; behind it
    painted = acc.add(pts, [1.0, 2.0], (0.0, 0.0, 0.0), images=[(img, cam)])
    np.testing.assert_array_equal(painted.rgb[0], (10, 200, 30))
    assert np.isnan(painted.rgb[1]).all() and painted.seen.tolist() == [True, False]
    img[:] = 0                                                   # later images do not repaint stored scans
    frame = acc.project((1.0, 0.0, 0.0))                         # the car moved 1 m forward
    r, c = np.argwhere(frame.count[:, :] > 0)[0]
    np.testing.assert_allclose(cell_centers(frame.spec)[r, c], (4.1, 0.3), atol=0.1 + 1e-9)
    assert np.all(np.abs(frame.channels[2:, r, c] - (10, 200, 30)) < 256 / COLOUR_BINS)
    r2, c2 = np.argwhere(frame.count > 0)[1]
    assert np.isnan(frame.channels[2:, r2, c2]).all() and frame.channels[0, r2, c2] == 2.0


def test_a_point_ten_metres_ahead_lands_in_the_upper_half_centre_column():
    spec = BevGridSpec()
    frame = project_bev([(np.array([[10.05, 0.1, -1.5]]), np.array([7.0]), np.eye(4))], spec=spec)
    assert spec.shape == (256, 256)
    r, c = np.argwhere(frame.count > 0)[0]
    assert (r, c) == (77, 127) and r < spec.shape[0] // 2
    np.testing.assert_allclose(cell_centers(spec)[r, c], (10.1, 0.1), atol=1e-9)
    assert frame.resolution[r, c] == pytest.approx(0.2)
    assert frame.channels[0, r, c] == 7.0 and frame.channels[1, r, c] == pytest.approx(-1.5)
    assert frame.n_points == 1


def test_cell_centers_follow_rep103_row0_forward_col0_left():
    spec = BevGridSpec(forward=30.0, back=10.0, left=4.0, right=6.0, resolutions=(0.5, 1.0))
    cc = cell_centers(spec)
    assert cc.shape == (80, 20, 2)
    np.testing.assert_allclose(cc[0, 0], (29.75, 3.75))
    np.testing.assert_allclose(cc[-1, -1], (-9.75, -5.75))


def test_cell_centers_match_the_hd_map_label_rasterizer():
    hd_raster = pytest.importorskip("src.maps.hd_raster")
    spec = BevGridSpec.square(12.8, (0.2, 0.4))
    np.testing.assert_allclose(cell_centers(spec), hd_raster.grid_coordinates((0.0, 0.0), 0.0, spec.shape, 0.2),
                               atol=1e-9)


def _reference_cells(pts, spec):
    r = np.floor((spec.forward - pts[:, 0]) / spec.resolution).astype(int)
    c = np.floor((spec.left - pts[:, 1]) / spec.resolution).astype(int)
    return r, c


def test_mean_min_median_per_cell_match_numpy():
    rng = np.random.default_rng(1)
    spec = BevGridSpec(2.0, 2.0, 2.0, 2.0, (0.5,))
    n = 3000
    pts = np.c_[rng.uniform(-2.4, 2.4, (n, 2)), rng.normal(0, 1, n)]
    # keep points off the cell borders: float32 rounding must not decide the cell
    frac = np.abs(((pts[:, :2] + 2.0) / 0.5) % 1.0 - 0.5)
    pts = pts[(frac < 0.49).all(axis=1)]
    n = len(pts)
    inten = rng.uniform(0, 100, n)
    rgb = rng.integers(0, 256, (n, 3)).astype(np.float32)
    rgb[rng.random(n) < 0.2] = np.nan
    frame = project_bev([(pts, inten, np.eye(4))], [rgb], spec)
    r, c = _reference_cells(pts, spec)
    inside = (r >= 0) & (r < 8) & (c >= 0) & (c < 8)
    assert frame.n_points == inside.sum()
    width = 256 / COLOUR_BINS
    checked_median = 0
    for i in range(8):
        for j in range(8):
            sel = inside & (r == i) & (c == j)
            assert frame.count[i, j] == sel.sum()
            assert frame.channels[0, i, j] == pytest.approx(inten[sel].mean(), rel=1e-5)
            assert frame.channels[1, i, j] == pytest.approx(pts[sel, 2].min(), abs=1e-5)
            col = rgb[sel]
            col = col[np.isfinite(col[:, 0])]
            assert frame.colour_resolution[i, j] == pytest.approx(0.5)
            for k in range(3):
                v = np.sort(col[:, k])
                lower = v[(len(v) - 1) // 2]
                est = frame.channels[2 + k, i, j]
                assert abs(est - lower) < width
                if len(v) % 2:
                    assert abs(est - np.median(v)) < width
                checked_median += 1
    assert checked_median == 8 * 8 * 3


def test_a_cell_empty_at_fine_resolution_takes_the_coarser_value():
    spec = BevGridSpec(0.8, 0.8, 0.8, 0.8, (0.2, 0.4, 0.8))    # 8 x 8 fine cells, 2 x 2 at 0.8 m
    # two points in fine cell (0, 0) = x in (0.6, 0.8], y in (0.6, 0.8]; nothing else in its 0.4 m block
    pts = np.array([[0.7, 0.7, 0.3], [0.75, 0.65, 0.1],
                    [-0.5, -0.5, 2.0]])                          # fine cell (6, 6)
    inten = np.array([1.0, 3.0, 10.0])
    rgb = np.array([[np.nan] * 3, [np.nan] * 3, [80.0, 80.0, 80.0]])
    frame = project_bev([(pts, inten, np.eye(4))], [rgb], spec)
    res, ch = frame.resolution, frame.channels
    assert res[0, 0] == pytest.approx(0.2) and ch[0, 0, 0] == 2.0 and ch[1, 0, 0] == pytest.approx(0.1)
    for cell in ((0, 1), (1, 0), (1, 1)):                       # same 0.4 m block, empty at 0.2 m
        assert res[cell] == pytest.approx(0.4) and ch[0][cell] == 2.0
    for cell in ((0, 2), (3, 3), (2, 0)):                       # same 0.8 m block, other 0.4 m blocks
        assert res[cell] == pytest.approx(0.8) and ch[0][cell] == 2.0 and ch[1][cell] == pytest.approx(0.1)
    assert np.isnan(res[0, 5]) and np.isnan(ch[:, 0, 5]).all()  # 0.8 m block with no point
    assert res[6, 6] == pytest.approx(0.2) and ch[0, 6, 6] == 10.0
    # colour is its own choice: none in the (0, 0) block, the (6, 6) point's colour in its own block
    assert np.isnan(frame.colour_resolution[0, 0]) and np.isnan(ch[2, 0, 0])
    assert frame.colour_resolution[6, 6] == pytest.approx(0.2)
    assert frame.colour_resolution[7, 7] == pytest.approx(0.4)
    assert frame.colour_resolution[4, 4] == pytest.approx(0.8)
    assert abs(ch[2, 6, 6] - 80) < 256 / COLOUR_BINS
    assert frame.valid_fraction == pytest.approx(32 / 64)


def test_clouds_without_colour_count_for_lidar_but_not_for_colour():
    spec = BevGridSpec(0.8, 0.8, 0.8, 0.8, (0.2, 0.4))
    plain = (np.array([[0.7, 0.7, 0.0], [0.7, 0.7, 0.2]]), [1.0, 1.0], np.eye(4))     # fine cell (0, 0)
    painted = (np.array([[0.5, 0.5, 0.0]]), [5.0], np.eye(4))                         # fine cell (1, 1)
    frame = project_bev([plain, painted], [None, np.array([[200.0, 100.0, 0.0]])], spec)
    assert frame.count[0, 0] == 2 and frame.resolution[0, 0] == pytest.approx(0.2)
    assert frame.colour_resolution[0, 0] == pytest.approx(0.4) and frame.colour_resolution[1, 1] == pytest.approx(0.2)
    np.testing.assert_allclose(frame.channels[2:, 0, 0], frame.channels[2:, 1, 1])
    assert abs(frame.channels[2, 1, 1] - 200) < 8 and abs(frame.channels[4, 1, 1] - 0) < 8


def _static_world(rng, n):
    return np.c_[rng.uniform(-40, 40, (n, 2)), rng.normal(-1.5, 0.3, n)]


def _to_vehicle(world, t_world_vehicle):
    inv = np.linalg.inv(t_world_vehicle)
    return world @ inv[:3, :3].T + inv[:3, 3]


def test_a_static_point_seen_from_two_poses_lands_in_the_same_cell():
    spec = BevGridSpec()
    world = np.array([[105.03, 203.07, 0.2]])
    poses = [pose_matrix((100.0, 200.0, 0.3)), pose_matrix((102.0, 201.5, 0.5))]
    acc = BevAccumulator(spec, n_scans=4)
    for t in poses:
        acc.add(_to_vehicle(world, t), [1.0], t)
    frame = acc.project(poses[-1])
    expected = project_bev([(_to_vehicle(world, poses[-1]), [1.0], np.eye(4))], spec=spec)
    assert frame.count.sum() == 2
    np.testing.assert_array_equal(np.argwhere(frame.count), np.argwhere(expected.count))
    assert frame.count[tuple(np.argwhere(frame.count)[0])] == 2


def test_accumulator_equals_the_functional_form_and_keeps_n_scans():
    rng = np.random.default_rng(3)
    spec = BevGridSpec(12.8, 12.8, 12.8, 12.8, (0.2, 0.4, 0.8))
    world = _static_world(rng, 60000)
    acc = BevAccumulator(spec, n_scans=3)
    clouds, rgbs, poses = [], [], []
    for k in range(5):
        t = pose_matrix((3.0 * k, 0.5 * k, 0.2 * k, 0.05 * k))
        tilt = np.eye(4)
        tilt[:3, :3] = np.array([[1, 0, 0], [0, np.cos(0.03), -np.sin(0.03)], [0, np.sin(0.03), np.cos(0.03)]])
        t = t @ tilt                                            # a little roll: heights depend on x, y
        pick = rng.choice(len(world), 20000, replace=False)
        pts = _to_vehicle(world[pick], t)
        inten = rng.uniform(0, 1, len(pick))
        rgb = rng.integers(0, 256, (len(pick), 3)).astype(np.float32)
        acc.add(pts, inten, t, rgb=rgb)
        clouds.append((pts, inten, t))
        rgbs.append(rgb)
        poses.append(t)
    assert len(acc) == 3
    now = poses[-1]
    frame = acc.project(now)
    inv_now = np.linalg.inv(now)
    ref = project_bev([(p, i, inv_now @ t) for p, i, t in clouds[-3:]], rgbs[-3:], spec)
    assert ref.n_points > 0 and abs(frame.n_points - ref.n_points) <= 3
    # float32 rounding differs between the two paths, so a point within ~1e-5 m of a cell border
    # may change cell; the cells of such points are allowed to differ, nothing else
    same = (frame.count == ref.count) & (frame.resolution == ref.resolution)
    assert (~same & (ref.count > 0)).sum() <= 6
    np.testing.assert_allclose(frame.channels[:, same], ref.channels[:, same], rtol=1e-4, atol=1e-4, equal_nan=True)


def test_empty_and_all_nan_clouds_give_an_all_nan_frame():
    spec = BevGridSpec.square(6.4)
    for frame in (project_bev([], spec=spec),
                  project_bev([(np.zeros((0, 3)), np.zeros(0), np.eye(4))], spec=spec),
                  project_bev([(np.full((5, 3), np.nan), np.ones(5), np.eye(4))], [np.zeros((5, 3))], spec),
                  BevAccumulator(spec).project((0, 0, 0))):
        assert frame.valid_fraction == 0 and np.isnan(frame.channels).all() and frame.n_points == 0
        assert frame.channels.shape == (5, 32, 32)
    acc = BevAccumulator(spec)
    acc.add(np.full((3, 3), np.nan), np.ones(3), (0, 0, 0))
    assert acc.project((0, 0, 0)).valid_fraction == 0
    acc.add(np.array([[100.0, 0.0, 0.0]]), [1.0], (0, 0, 0))    # far outside the grid
    assert acc.project((0, 0, 0)).valid_fraction == 0


def test_nan_points_are_dropped():
    spec = BevGridSpec.square(6.4)
    pts = np.array([[1.0, 1.0, 0.0], [np.nan, 0.0, 0.0], [1.05, 1.05, 2.0]])
    frame = project_bev([(pts, [2.0, 5.0, np.nan], np.eye(4))], spec=spec)
    clean = project_bev([(pts[:1], [2.0], np.eye(4))], spec=spec)
    np.testing.assert_array_equal(frame.channels, clean.channels)


def test_wrong_shapes_raise_naming_the_argument():
    spec = BevGridSpec.square(6.4)
    with pytest.raises(ValueError, match=r"clouds\[0\].*\(N, 3\)"):
        project_bev([(np.zeros((4, 2)), np.zeros(4), np.eye(4))], spec=spec)
    with pytest.raises(ValueError, match=r"clouds\[0\].*intensity.*\(4,\)"):
        project_bev([(np.zeros((4, 3)), np.zeros(3), np.eye(4))], spec=spec)
    with pytest.raises(ValueError, match="T_current_scan"):
        project_bev([(np.zeros((4, 3)), np.zeros(4), np.eye(3))], spec=spec)
    with pytest.raises(ValueError, match=r"rgb\[0\]"):
        project_bev([(np.zeros((4, 3)), np.zeros(4), np.eye(4))], [np.zeros((4, 4))], spec)
    with pytest.raises(ValueError, match="T_world_vehicle"):
        BevAccumulator(spec).add(np.zeros((4, 3)), np.zeros(4), np.zeros(5))
    with pytest.raises(ValueError, match="camera calibration of the wrong shape.*K"):
        CameraModel(np.eye(3)[:, :2], np.eye(4), 10, 10)
    with pytest.raises(ValueError, match="camera calibration of the wrong shape.*T_vehicle_camera"):
        CameraModel(np.eye(3), np.eye(4)[:3], 10, 10)
    with pytest.raises(ValueError, match=r"images\[0\].*\(80, 100, 3\)"):
        paint_points(np.zeros((2, 3)), [(np.zeros((10, 10, 3), np.uint8), camera())])
    with pytest.raises(ValueError, match="resolutions"):
        BevGridSpec(resolutions=(0.2, 0.3))
    with pytest.raises(ValueError, match="forward"):
        BevGridSpec(forward=25.5)


def test_real_semantickitti_scan_road_height_is_the_ground():
    path = need(SEMANTICKITTI / "000000.bin")
    scan = np.fromfile(path, dtype=np.float32).reshape(-1, 4)
    label = np.fromfile(path.with_suffix(".label"), dtype=np.uint32) & 0xFFFF
    spec = BevGridSpec()
    frame = project_bev([(scan[:, :3], scan[:, 3], np.eye(4))], spec=spec)
    inside = (np.abs(scan[:, 0]) < 25.6) & (np.abs(scan[:, 1]) < 25.6)
    assert frame.n_points == inside.sum()
    assert 0.3 < frame.valid_fraction < 1.0
    road = project_bev([(scan[label == 40, :3], scan[label == 40, 3], np.eye(4))], spec=spec)
    cells = road.count > 0
    # the Velodyne sits 1.73 m above the road on the KITTI car: the minimum height of road cells
    assert np.median(frame.channels[1][cells]) == pytest.approx(-1.73, abs=0.15)
    assert (frame.channels[1][cells] <= road.channels[1][cells] + 1e-6).all()


def _mixed_clouds(rng, spec_extent=6.0, n_clouds=4):
    clouds, rgbs = [], []
    for k in range(n_clouds):
        n = int(rng.integers(200, 3000))
        pts = np.c_[rng.uniform(-spec_extent, spec_extent, (n, 2)), rng.normal(0, 1, n)]
        t = pose_matrix((rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-3, 3)))
        rgb = rng.integers(0, 256, (n, 3)).astype(np.float32)
        rgb[rng.random(n) < 0.3] = np.nan
        clouds.append((pts, rng.uniform(0, 255, n), t))
        rgbs.append(None if k == 1 else rgb)
    return clouds, rgbs


def _assert_same_frame(a, b):
    np.testing.assert_array_equal(a.channels, b.channels)
    np.testing.assert_array_equal(a.resolution, b.resolution)
    np.testing.assert_array_equal(a.colour_resolution, b.colour_resolution)
    np.testing.assert_array_equal(a.count, b.count)
    assert a.n_points == b.n_points and a.n_read == b.n_read


def test_chunked_aggregation_equals_a_single_pass(monkeypatch):
    from src.runtime.maplite2.bev import aggregate as bev_aggregate
    spec = BevGridSpec(4.0, 2.4, 3.2, 4.0, (0.2, 0.4, 0.8))
    clouds, rgbs = _mixed_clouds(np.random.default_rng(7))
    whole = project_bev(clouds, rgbs, spec)
    monkeypatch.setattr(bev_aggregate, "CHUNK", 97)      # pieces split across many chunks
    _assert_same_frame(project_bev(clouds, rgbs, spec), whole)
    assert whole.n_points > 1000 and np.isfinite(whole.channels[2]).any()


def test_float64_histograms_give_the_same_frame(monkeypatch):
    from src.runtime.maplite2.bev import aggregate as bev_aggregate
    spec = BevGridSpec.square(9.6, (0.2, 0.8))
    clouds, rgbs = _mixed_clouds(np.random.default_rng(8))
    ref = project_bev(clouds, rgbs, spec)
    monkeypatch.setattr(bev_aggregate, "FLOAT32_EXACT", 10)    # take the float64 path
    _assert_same_frame(project_bev(clouds, rgbs, spec), ref)


def test_hist_median_is_within_a_bin_of_the_lower_middle_value():
    from src.runtime.maplite2.bev.aggregate import hist_median
    rng = np.random.default_rng(9)
    bins, rows = 32, 600
    width = 256 / bins
    hist = np.zeros((rows, bins + 1), np.float32)
    lowers = np.full(rows, np.nan)
    for r in range(rows):
        n = int(rng.integers(0, 40)) if r % 5 else 0
        v = np.sort(rng.integers(0, 256, n) if r % 3 else rng.integers(100, 108, n))
        hist[r, 0] = rng.integers(0, 5)                       # unseen points do not count
        np.add.at(hist[r], 1 + v * bins // 256, 1)
        if n:
            lowers[r] = v[(n - 1) // 2]
    est, seen = hist_median(hist, bins)
    assert np.array_equal(seen, hist[:, 1:].sum(axis=1).astype(np.int64))
    has = seen > 0
    assert np.isnan(est[~has]).all() and np.isfinite(est[has]).all() and (~has).sum() >= rows // 5
    assert np.all(np.abs(est[has] - lowers[has]) < width)
    est64, _ = hist_median(hist.astype(np.float64), bins)
    np.testing.assert_array_equal(est64, est)
    for odd_bins in (1, 7):                                   # other bin counts
        h = np.zeros((rows, odd_bins + 1), np.float32)
        for r in range(rows):
            np.add.at(h[r], 1 + rng.integers(0, 256, 9) * odd_bins // 256, 1)
        e, s = hist_median(h, odd_bins)
        assert np.all(s == 9) and np.all((e >= -0.5) & (e <= 255.5))


def test_culling_keeps_every_point_that_can_land_in_the_grid():
    from src.runtime.maplite2.bev.grid import grid_affine, invert_pose
    rng = np.random.default_rng(10)
    spec = BevGridSpec(9.6, 6.4, 8.0, 4.8, (0.2, 0.4, 0.8))
    acc = BevAccumulator(spec, n_scans=6)
    world = np.c_[rng.uniform(-60, 60, (30000, 2)), rng.normal(0, 2, 30000)]
    for k in range(6):
        t = pose_matrix((4.0 * k, 1.5 * k, 0.4 * k, 0.3 * k))
        rgb = None
        if k % 2:                        # painted scans store seen and unseen points apart: both are culled
            rgb = rng.integers(0, 256, (8000, 3)).astype(np.float32)
            rgb[rng.random(8000) < 0.4] = np.nan
        acc.add(_to_vehicle(world[rng.choice(len(world), 8000, replace=False)], t), np.ones(8000), t, rgb=rgb)
    assert 0 < acc.scans[1].n_seen < 8000 and acc.scans[0].n_seen == 0
    h, w = spec.shape
    read = total = 0
    for trial in range(12):
        now = pose_matrix((rng.uniform(-10, 30), rng.uniform(-10, 20), rng.uniform(-np.pi, np.pi), rng.uniform(-1, 1)))
        if trial % 2:                                        # roll and pitch too
            a, b = rng.uniform(-0.15, 0.15, 2)
            now[:3, :3] = now[:3, :3] @ np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]]) \
                @ np.array([[np.cos(b), 0, np.sin(b)], [0, 1, 0], [-np.sin(b), 0, np.cos(b)]])
        t_rel = now.copy()
        t_rel[:3, 3] -= acc.origin
        aff = grid_affine(spec, invert_pose(t_rel))
        for s, ranges in zip(acc.scans, acc._ranges(t_rel)):
            rc = s.points.astype(np.float64) @ aff[:2, :3].T + aff[:2, 3]
            lands = (rc[:, 0] >= 1) & (rc[:, 0] < h + 1) & (rc[:, 1] >= 1) & (rc[:, 1] < w + 1)
            kept = np.zeros(len(s.points), bool)
            for a, b in ranges:
                kept[a:b] = True
                assert b <= s.n_seen or a >= s.n_seen            # a range is all seen or all unseen
            assert not (lands & ~kept).any()
            read += kept.sum()
            total += len(kept)
    assert read < 0.5 * total                                 # and it does skip most of the rest


def _reference_median(values, bins):
    """Interpolated median of integer colours 0..255 in ``bins`` equal bins, straight from the sorted
    values: the bin of the lower middle value, the values below it and in it (the definition
    ``hist_median`` implements with cumulative histograms)."""
    width = 256 / bins
    v = np.sort(values)
    n = len(v)
    b = int(v[(n - 1) // 2] // width)
    below = int((v < b * width).sum())
    in_bin = int(((v >= b * width) & (v < (b + 1) * width)).sum())
    return np.float32((b + ((n - 1) / 2.0 - below + 0.5) / in_bin) * width - 0.5)


def _reference_frame(pts, inten, rgb, spec):
    """Per output cell, the finest level whose block holds points (lidar) or coloured points (colour),
    by direct selection over all points: channels (5, H, W), resolution, colour_resolution, count."""
    h, w = spec.shape
    r, c = _reference_cells(pts, spec)
    inside = (r >= 0) & (r < h) & (c >= 0) & (c < w)
    seen = np.isfinite(rgb).all(axis=1)
    out = np.full((5, h, w), np.nan, np.float32)
    res = np.full((h, w), np.nan, np.float32)
    cres = np.full((h, w), np.nan, np.float32)
    count = np.zeros((h, w), np.int64)
    for i in range(h):
        for j in range(w):
            count[i, j] = (inside & (r == i) & (c == j)).sum()
            lidar_done = colour_done = False
            for level, f in enumerate(spec.factors()):
                sel = inside & (r // f == i // f) & (c // f == j // f)
                if not lidar_done and sel.any():
                    out[0, i, j] = np.float32(inten[sel].sum() / sel.sum())
                    out[1, i, j] = pts[sel, 2].min()
                    res[i, j] = spec.resolutions[level]
                    lidar_done = True
                if not colour_done and (sel & seen).any():
                    for k in range(3):
                        out[2 + k, i, j] = _reference_median(rgb[sel & seen, k], COLOUR_BINS)
                    cres[i, j] = spec.resolutions[level]
                    colour_done = True
    return out, res, cres, count


def test_frames_equal_a_direct_per_cell_reference_exactly():
    """Mean intensity, minimum height, interpolated median colour, counts and the level choices of
    both the accumulator (seen and unseen points stored apart) and the functional form are exactly
    those of a direct per-cell computation, on a sparse random cloud where many fine cells are
    empty and coarse levels fill in."""
    rng = np.random.default_rng(11)
    spec = BevGridSpec(1.6, 1.6, 1.6, 1.6, (0.2, 0.4, 0.8))       # 16 x 16 fine cells
    now = pose_matrix((1.0, 0.5, 0.3))
    inv_now = np.linalg.inv(now)
    acc = BevAccumulator(spec, n_scans=4)
    clouds, rgbs, ref_pts, ref_inten, ref_rgb = [], [], [], [], []
    for k in range(4):
        t = pose_matrix((0.3 * k, 0.2 * k, 0.1 * k))
        n = 160 if k else 400
        local = rng.uniform(-2.2, 2.2, (n, 2)) if k else rng.uniform(0.0, 0.7, (n, 2))   # scan 0: a dense patch
        cur = np.c_[local, rng.normal(0, 1, n)]                  # current-frame points
        u = (spec.forward - cur[:, 0]) / spec.resolution
        v = (spec.left - cur[:, 1]) / spec.resolution
        off = lambda a: np.abs(a - np.floor(a) - 0.5) < 0.49      # float32 rounding must not decide the cell
        cur = cur[off(u) & off(v)]
        n = len(cur)
        world = cur @ now[:3, :3].T + now[:3, 3]
        pts = _to_vehicle(world, t)
        inten = rng.integers(0, 256, n).astype(np.float64)       # integers: every sum is exact in any order
        rgb = rng.integers(0, 256, (n, 3)).astype(np.float32)
        rgb[rng.random(n) < 0.35] = np.nan
        if k == 2:
            rgb = None                                           # a scan no camera painted
        acc.add(pts, inten, t, rgb=rgb)
        clouds.append((pts, inten, inv_now @ t))
        rgbs.append(rgb)
        ref_pts.append(cur)
        ref_inten.append(inten)
        ref_rgb.append(np.full((n, 3), np.nan, np.float32) if rgb is None else rgb)
    channels, res, cres, count = _reference_frame(np.concatenate(ref_pts), np.concatenate(ref_inten),
                                                  np.concatenate(ref_rgb), spec)
    assert (count == 0).sum() > 40 and np.isfinite(cres).sum() > 100      # coarse levels are exercised
    levels = lambda a: set(np.round(a[np.isfinite(a)].astype(float), 3).tolist())
    assert levels(res) == levels(cres) == {0.2, 0.4, 0.8}
    assert count.max() > 20
    for frame in (acc.project(now), project_bev(clouds, rgbs, spec)):
        np.testing.assert_array_equal(frame.count, count)
        np.testing.assert_array_equal(frame.resolution, res)
        np.testing.assert_array_equal(frame.colour_resolution, cres)
        np.testing.assert_array_equal(frame.channels, channels)
        assert frame.n_points == count.sum()
