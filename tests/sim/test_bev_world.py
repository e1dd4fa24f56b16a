"""The BEV world (thesis 4.3.2, 4.4.1): scene physics, sensors, SDT, labels and the on-disk dataset."""

import json
from dataclasses import replace

import numpy as np
import pytest

from src.data.bev.frames import read_bev_dataset
from src.maps.errors import MapFormatError
from src.maps.hd_raster import LabelRasterizer, grid_coordinates
from src.maps.sd_map import SDEdge, SDMap, SDNode
from src.runtime.maplite2.bev.projection import BevGridSpec, CameraModel
from src.runtime.maplite2.bev.sdt import sd_distance_channel
from src.sim.bev.cameras import make_cameras, pixel_rays
from src.sim.bev.drive import plan_drives
from src.sim.bev.layout import assume_markings
from src.sim.bev.lidar import LidarParams
from src.sim.bev.obstacles import CAR, Obstacles
from src.sim.bev.raycast import cast
from src.sim.bev.scene import Region, Scene, SceneParams
from src.sim.bev.world import FrameMaker, generate, load_map, render_map
from tests.helpers.bev_world import TINY, straight_road, tiny_config, tiny_job
from tests.helpers.real_maps import ANGLET

pytestmark = pytest.mark.skipif(not ANGLET.is_file(), reason="real HD map fixtures not present")
ONE_DRIVE = {"tiny": {"drives": {"train": 1, "val": 1, "heldout": 1}}}   # world sizes: one drive per map


def _flat_region(z: float = 0.0, size: int = 200, cell: float = 0.1) -> Region:
    return Region(np.array([-10.0, -10.0]), cell, np.zeros((size, size), np.uint8),
                  np.full((size, size), z, np.float32), np.zeros((2, size, size), np.float16),
                  np.zeros((size, size), np.float16))


def _no_obstacles() -> Obstacles:
    return Obstacles(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), np.zeros(0, int), np.zeros(0),
                     np.zeros((0, 3)), np.zeros(0))


def _car(x: float, y: float) -> Obstacles:
    return Obstacles(np.array([[x, y, 0.75]]), np.array([[2.25, 0.9, 0.75]]), np.zeros(1), np.array([CAR]),
                     np.array([0.3]), np.array([[0.6, 0.1, 0.1]]), np.zeros(1))


# ---------------------------------------------------------------- ray casting (known answers)
def test_ray_meets_flat_ground_and_box_at_the_exact_distance():
    region = _flat_region(z=0.0)
    d = np.array([[0.6, 0.0, -0.8], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    t, which, normal = cast(region, _car(6.0, 0.0), np.array([0.0, 0.0, 1.0]), d, 0.5, 50.0,
                            np.random.default_rng(0))
    assert t[0] == pytest.approx(1.25, abs=0.01) and which[0] == -1 and normal[0] == pytest.approx([0, 0, 1])
    assert t[1] == pytest.approx(6.0 - 2.25) and which[1] == 0 and normal[1] == pytest.approx([-1, 0, 0])
    assert np.isinf(t[2]) and which[2] == -1       # the sky


def test_camera_rays_and_runtime_camera_model_agree():
    cam = make_cameras()[1]
    model = CameraModel(cam.K, cam.T_vehicle_camera, cam.width, cam.height)
    rays = pixel_rays(cam)
    k = 37 * cam.width + 101                       # pixel (u=101, v=37)
    p = cam.T_vehicle_camera[:3, 3] + 7.0 * rays[k]
    uv, inside, _ = model.project(p[None])
    assert inside[0] and uv[0] == pytest.approx([101.0 + 0.5, 37.0 + 0.5], abs=1e-6)   # pixel centre


# ---------------------------------------------------------------- SDT channel
def test_sdt_is_zero_on_the_sd_centreline_and_grows_away_from_it():
    sd = SDMap({0: SDNode(0, np.array([-100.0, 0.0]), "terminal"), 1: SDNode(1, np.array([100.0, 0.0]), "terminal")},
               [SDEdge(0, 0, 1, np.array([[-100.0, 0.0], [100.0, 0.0]]))])
    spec = BevGridSpec.square(25.6)
    # vehicle 3.1 m right of the line, heading +x: the line runs along a column of cell centres
    dist = sd_distance_channel(sd, (0.0, -3.1, 0.0), spec, clip_m=10.0)   # as the world renders it
    y_cells = spec.left - (np.arange(spec.shape[1]) + 0.5) * spec.resolution     # per column
    expect = np.minimum(np.abs(y_cells - 3.1), 10.0)
    assert dist.shape == spec.shape and np.isfinite(dist).all()
    assert np.abs(dist - expect[None, :]).max() <= spec.resolution / 2 + 1e-6
    on_line = np.argmin(np.abs(y_cells - 3.1))
    assert dist[:, on_line].max() == 0.0
    assert dist[:, 0].min() == pytest.approx(12.7 - 3.1, abs=0.05) and dist.max() == 10.0   # clipped
    assert np.all(np.diff(dist[64, on_line:on_line + 40]) > 0)      # grows to the right of the line


# ---------------------------------------------------------------- one frame on a straight road
@pytest.fixture(scope="module")
def road():
    hd = straight_road()
    scene = Scene(hd, TINY["scene"], seed=3)
    return hd, scene


def _one_frame(hd, scene, obstacles, seed=0):
    scene.obstacles = obstacles
    job = tiny_job()
    job.lidar = LidarParams()          # one full-density scan (the tiny one is too sparse for paint)
    maker = FrameMaker(hd, scene, job)
    region = scene.region(np.array([-30.0, -30.0]), np.array([30.0, 30.0]))
    T = scene.ground_pose(0.0, -1.75, 0.0)
    maker.scan(region, T, np.array([0.3, 0.2, 0.93]), np.random.default_rng(seed))
    return maker.frame(T, 0.0, -1.75, 0.0), maker.spec


def _cells(spec, x0, x1, y0, y1):
    """Boolean mask of grid cells whose centres lie in the vehicle-frame box."""
    h, w = spec.shape
    x = spec.forward - (np.arange(h) + 0.5) * spec.resolution
    y = spec.left - (np.arange(w) + 0.5) * spec.resolution
    return ((x >= x0) & (x <= x1))[:, None] & ((y >= y0) & (y <= y1))[None, :]


def test_road_is_asphalt_dark_and_flat_and_lines_are_brighter(road):
    hd, scene = road
    (ch, lab), spec = _one_frame(hd, scene, _no_obstacles())
    inten, height = ch[0], ch[1]
    is_road, is_line = (lab == 1) & np.isfinite(inten), (lab == 3) & np.isfinite(inten)
    assert is_road.sum() > 500 and is_line.sum() > 20
    assert 0.02 < np.median(inten[is_road]) < 0.15             # asphalt reflectivity 0.12 x incidence falloff
    assert abs(np.median(height[is_road])) < 0.03              # the road is the vehicle's ground plane
    assert np.mean(inten[is_line]) > 1.5 * np.mean(inten[is_road])
    off = (lab == 0) & np.isfinite(height) & _cells(spec, -8, 8, -9, -5)   # beyond the right curb
    assert np.median(height[off]) > 0.1                        # curb step 0.12-0.15 m
    rgb = ch[2:5][:, is_road & np.isfinite(ch[2])]
    assert rgb.shape[1] > 100 and np.all(np.abs(np.median(rgb, axis=1) - np.median(rgb)) < 0.05)  # grey


def test_parked_car_leaves_missing_data_behind_it(road):
    hd, scene = road
    (_ch_free, lab_free), spec = _one_frame(hd, scene, _no_obstacles())
    # a car in the other lane, 3.75 m to the left of the ego car; cells 3-7 m beyond it
    (ch_car, lab_car), _ = _one_frame(hd, scene, _car(1.0, 2.0))
    shadow = _cells(spec, 0.0, 2.0, 5.5, 9.0)
    assert (lab_free[shadow] != 255).mean() > 0.9
    assert (lab_car[shadow] == 255).mean() > 0.9
    assert np.isnan(ch_car[0][shadow]).mean() > 0.9
    # the car itself is seen: tall points at its place
    top = _cells(spec, -0.5, 2.5, 3.9, 4.6) & np.isfinite(ch_car[1])
    assert top.any() and np.nanmax(ch_car[1][top]) > 1.0


# ---------------------------------------------------------------- the dataset on disk
@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("bev") / "ds"
    summary = generate(str(root), maps={"anglet": str(ANGLET)}, split={"val": ["anglet"]},
                       sizes=ONE_DRIVE, size="tiny", seed=5,
                       progress=False, **tiny_config())
    return root, summary


def test_written_dataset_passes_the_reader(dataset):
    root, summary = dataset
    ds = read_bev_dataset(root)
    m = ds.maps["anglet"]
    assert m.split == "val" and 2 <= len(m) == summary["frames"]["anglet"]
    assert ds.shape == (128, 128) and ds.resolution_m == 0.2
    assert not np.isnan(np.asarray(m.bev[:, 5], np.float32)).any()
    valid = np.asarray(m.labels) != 255
    assert 0.5 < valid.mean() < 1.0 and summary["valid_fraction"]["all"] == pytest.approx(valid.mean(), abs=1e-3)
    assert abs(sum(summary["class_shares"].values()) - 1) < 1e-3


def _union_labels(raster, center, yaw, shape, res):
    """Independent reference labels: a cell takes the class of every road / intersection / line
    polygon that contains its centre (matplotlib point-in-polygon), later classes on top."""
    from matplotlib.path import Path

    xy = grid_coordinates(center, yaw, shape, res).reshape(-1, 2)
    out = np.zeros(len(xy), np.uint8)
    for key, value in (("road", 1), ("intersection", 2), ("lines", 3)):
        for p in getattr(raster, key):
            out[Path(p).contains_points(xy)] = value
    return out.reshape(shape)


def test_labels_agree_with_the_hd_map(dataset):
    root, _ = dataset
    m = read_bev_dataset(root).maps["anglet"]
    hd = assume_markings(load_map(ANGLET))
    raster = LabelRasterizer(hd, lane_line_width_m=SceneParams().line_width_m + 0.2)   # cells the paint touches
    for i in range(len(m)):
        x, y, yaw = m.poses["x"][i], m.poses["y"][i], m.poses["yaw"][i]
        expect = _union_labels(raster, (x, y), yaw, (128, 128), 0.2)
        lab = np.asarray(m.labels[i])
        valid = lab != 255
        assert np.mean(lab[valid] != expect[valid]) < 1e-3      # cell centres exactly on an edge may differ
        # invalid exactly where the BEV has neither intensity nor height
        bev = np.asarray(m.bev[i], np.float32)
        assert np.array_equal(~valid, np.isnan(bev[0]) & np.isnan(bev[1]))
    assert (np.asarray(m.labels) == 2).any()      # the drive traverses Anglet's intersection


def test_existing_dataset_with_the_same_settings_is_not_rewritten(dataset):
    root, _ = dataset
    before = (root / "manifest.json").stat().st_mtime_ns
    again = generate(str(root), maps={"anglet": str(ANGLET)}, split={"val": ["anglet"]},
                     sizes=ONE_DRIVE, size="tiny", seed=5,
                     progress=False, **tiny_config())
    assert again["status"] == "complete, not rewritten"
    assert (root / "manifest.json").stat().st_mtime_ns == before
    assert json.loads((root / "manifest.json").read_text())["generator"]["seed"] == 5


def test_same_seed_reproduces_the_same_frames():
    job = tiny_job(ANGLET, seed=2)
    job.drive = replace(job.drive, before_s=1.0, after_s=0.0)     # a short drive: a few scans
    job.frame = replace(job.frame, frame_every_s=1.0)
    a, b = render_map(job), render_map(job)
    assert len(a["bev"]) >= 2
    assert np.array_equal(a["bev"], b["bev"], equal_nan=True) and np.array_equal(a["labels"], b["labels"])
    assert a["poses"] == b["poses"]
    hd, job = load_map(ANGLET), tiny_job(ANGLET)
    drives = [plan_drives(hd, 2, job.drive, 1.0, seed)[0] for seed in (2, 2, 3)]
    assert np.array_equal(drives[0].path, drives[1].path) and not np.array_equal(drives[0].path, drives[2].path)


def test_a_map_that_fails_to_load_names_the_file(tmp_path):
    bad = tmp_path / "broken_map.xml"
    bad.write_text("<commonRoad><lanelet id='1'><leftBound>")
    with pytest.raises(MapFormatError, match="broken_map.xml"):
        generate(str(tmp_path / "ds"), maps={"broken": str(bad)}, split={"train": ["broken"]}, sizes=ONE_DRIVE,
                 size="tiny", progress=False)
    with pytest.raises(MapFormatError, match="no_such_map.osm"):
        load_map(tmp_path / "no_such_map.osm")
    assert not (tmp_path / "ds" / "manifest.json").exists()


def test_split_lists_must_name_known_maps(tmp_path):
    with pytest.raises(ValueError, match="not in maps"):
        generate(str(tmp_path), maps={"a": str(ANGLET)}, split={"train": ["b"]}, sizes=ONE_DRIVE, size="tiny",
                 progress=False)


def test_config_composes_with_real_maps_and_dataclass_parameters():
    from pathlib import Path

    from omegaconf import OmegaConf

    from src.sim.bev.cameras import CameraParams
    from src.sim.bev.drive import DriveParams
    from src.sim.bev.scene import SceneParams
    from src.sim.bev.world import FrameParams, _params
    from tests.helpers.hydra import compose
    from tests.helpers.paths import ROOT

    cfg = compose("simulate", ["world=bev", f"paths.root_dir={ROOT}"])
    world = OmegaConf.to_container(cfg.world, resolve=True)
    assert world["_target_"] == "src.sim.bev.world.generate" and world["root"].endswith("data/bev_synth")
    assert all(Path(p).is_file() for p in world["maps"].values())
    named = [n for names in world["split"].values() for n in names]
    assert sorted(named) == sorted(world["maps"]) and set(world["split"]) == {"train", "val", "heldout"}
    assert set(world["sizes"]) == {"default", "full"}
    for cls, key in ((SceneParams, "scene"), (DriveParams, "drive"), (LidarParams, "lidar"),
                     (CameraParams, "cameras"), (FrameParams, "frame")):
        _params(cls, world[key])          # every key is a dataclass field
    assert FrameParams().accumulate_s == 4.0 and len(LidarParams().mounts) == 4 and len(CameraParams().mounts) == 6
