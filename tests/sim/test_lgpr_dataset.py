"""End to end: a tiny synthetic GROUNDED through the writer, read back with the reader."""

import json
import shutil

import numpy as np
import pytest

from src.data.grounded import layout
from src.data.grounded.reader import GroundedDataset
from src.geometry.angles import angle_diff
from src.sim.lgpr.calibration import DayCalibration
from src.sim.lgpr.dataset import World, WorldParams, build_plan, generate_dataset, load_manifest
from src.sim.lgpr.properties import frame_correlation
from src.sim.lgpr.radar import depth_axis
from src.sim.lgpr.vehicle import drive, epoch_seconds, record

TINY = {"default_road_types": ["urban", "rural"], "default_route_length_m": 30.0, "default_runs_per_weather": 1,
        "default_multilane_routes": [0], "default_multilane_lanes": ["changing"]}


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    root = tmp_path_factory.mktemp("lgpr") / "ds"
    summary = generate_dataset(root, catalogue=TINY, workers=2, progress=False)
    yield root, summary
    shutil.rmtree(root, ignore_errors=True)  # thousands of frame files: do not leave them to pytest


def test_summary_and_layout(tiny):
    root, summary = tiny
    assert summary["runs"] == 7 and not summary["skipped"]
    assert summary["frames"] > 7 * 250
    ds = GroundedDataset(root)
    assert ds.run_ids == list(range(1, 8))
    infos = [ds.info(i) for i in ds.run_ids]
    assert {i.weather for i in infos} == {"clear", "rain", "snow"}
    assert {i.lane for i in infos} == {"right", "changing"}
    assert all(i.sensors == ("lgpr", "gps", "odom") for i in infos)
    assert all(0.02 < i.length < 0.04 and i.duration > 2.0 for i in infos)
    assert len({i.date for i in infos}) >= 5
    assert not list((root / layout.RUNS_DIR).glob(".run_*"))  # nothing half-written
    cal = ds.calibration()
    ext = cal.extrinsic("vehicle_to_lgpr") if hasattr(cal, "extrinsic") else None
    if ext is not None:
        assert ext.translation[0] < -0.5 and abs(ext.translation[1]) < 1e-9


def test_ground_truth_matches_the_generated_trajectory(tiny):
    root, _ = tiny
    ds = GroundedDataset(root)
    params = WorldParams.build(catalogue=TINY)
    routes, plans = build_plan(params)
    world = World(params, routes)
    for pl in (plans[0], plans[3], plans[-1]):
        rng = np.random.default_rng(pl.seed)
        route = world.routes[pl.info.route_id]
        traj = drive(route, pl.info.lane, pl.info.direction, pl.info.road_type, params.vehicle, rng)
        rec = record(traj, route, pl.info.road_type, epoch_seconds(pl.info.date, pl.hour),
                     params.radar.offset_behind_axle_m, params.sensors, rng)
        gt = ds.run(pl.run_id).ground_truth()
        assert len(gt) == rec.lgpr_t.size
        assert np.allclose(gt["timestamp"], rec.lgpr_t, atol=1e-6)
        err = np.hypot(gt["x"] - rec.lgpr_pose["x"], gt["y"] - rec.lgpr_pose["y"])
        assert np.sqrt(np.mean(err ** 2)) < 0.05 and err.max() < 0.12  # RTK-grade truth (~2 cm)
        assert np.max(np.abs(angle_diff(gt["yaw"], rec.lgpr_pose["yaw"]))) < 0.01
        assert np.max(np.abs(gt["roll"] - rec.lgpr_pose["roll"])) < 0.005
        index = ds.run(pl.run_id).lgpr_index()
        assert "lgpr_utm_x" in index.columns
        lgpr_err = np.hypot(index["lgpr_utm_x"] - rec.lgpr_gps[:, 0], index["lgpr_utm_y"] - rec.lgpr_gps[:, 1])
        assert lgpr_err.max() < 1e-3


def test_frames_read_back_are_consistent(tiny):
    root, _ = tiny
    ds = GroundedDataset(root)
    manifest = load_manifest(root)
    depth = depth_axis()["depth_m"]
    for rid in (1, 3):
        run = ds.run(rid)
        ids = run.lgpr_index()["frame_id"].astype(int)[:40]
        raw = run.lgpr_frames(ids, kind="gpr")
        gmr = run.lgpr_frames(ids, kind="gmr")
        assert raw.dtype == np.int8 and raw.shape == (40, 11, 369)
        day = DayCalibration.for_date(ds.info(rid).date, 0, depth)
        assert np.array_equal(gmr, day.remove_mean(raw))
        # consecutive frames a few cm apart are similar (continuity)
        r = frame_correlation(gmr[:-1].astype(float), gmr[1:].astype(float))
        assert np.median(r) > 0.6
    truth = manifest["run_truth"]
    assert truth["3"]["ground"]["weather"] == "rain" and truth["3"]["ground"]["stretch"] > 1.0
    assert truth["1"]["ground"]["stretch"] == 1.0


def test_rain_run_is_stretched_against_clear_run_of_same_route(tiny):
    """Same route, same lane: frames of the rain run at the clear run's poses correlate better once
    the rain stretch from the manifest is undone (uses only the reader's ground truth)."""
    from scipy.spatial import cKDTree

    from src.sim.lgpr.properties import undo_stretch

    root, _ = tiny
    ds = GroundedDataset(root)
    stretch = load_manifest(root)["run_truth"]["3"]["ground"]["stretch"]
    a, b = ds.run(1), ds.run(3)  # route 0: clear, rain
    ga, gb = a.ground_truth(), b.ground_truth()
    d, j = cKDTree(np.c_[gb["x"], gb["y"]]).query(np.c_[ga["x"], ga["y"]])
    near = np.argsort(d)[:40]  # the closest pose pairs of the two drives (wander differs per run)
    assert d[near].max() < 0.3
    fa = a.lgpr_frames(ga["frame_id"][near].astype(int)).astype(float)
    fb = b.lgpr_frames(gb["frame_id"][j[near]].astype(int)).astype(float)
    raw_r = np.median(frame_correlation(fa, fb))
    fixed_r = np.median(frame_correlation(fa, undo_stretch(fb, stretch)))
    assert fixed_r > raw_r


def test_idempotent_skip_mismatch_and_overwrite(tiny, tmp_path):
    root, summary = tiny
    again = generate_dataset(root, catalogue=TINY, workers=1, progress=False)
    assert again["skipped"] and again["frames"] == summary["frames"]
    with pytest.raises(FileExistsError, match="overwrite"):
        generate_dataset(root, catalogue=TINY, seed=5, workers=1, progress=False)
    # a fresh, smaller world in another root: overwrite regenerates and replaces the manifest
    small = dict(TINY, default_road_types=["rural"], default_multilane_routes=[])
    other = tmp_path / "ds2"
    first = generate_dataset(other, catalogue=small, workers=1, progress=False)
    assert first["runs"] == 3
    redo = generate_dataset(other, catalogue=small, seed=3, workers=1, overwrite=True, progress=False)
    assert not redo["skipped"] and redo["runs"] == 3
    doc = json.loads((other / "manifest.json").read_text())
    assert doc["params"]["seed"] == 3
    assert not (other / "manifest.partial.json").exists()
    assert len(GroundedDataset(other).run_ids) == 3
    shutil.rmtree(other, ignore_errors=True)


def test_interrupted_generation_resumes(tmp_path):
    small = dict(TINY, default_road_types=["rural"], default_multilane_routes=[])
    root = tmp_path / "ds3"
    generate_dataset(root, catalogue=small, workers=1, progress=False)
    # damage: lose one run and runs.csv, as if killed before the end
    shutil.rmtree(layout.run_path(root, 2))
    (root / layout.RUNS_CSV).unlink()
    before = {k: v["frames"] for k, v in load_manifest(root)["run_truth"].items()}
    again = generate_dataset(root, catalogue=small, workers=1, progress=False)
    assert not again["skipped"] and again["runs"] == 3
    assert {k: v["frames"] for k, v in load_manifest(root)["run_truth"].items()} == before  # deterministic redo
    assert len(GroundedDataset(root).run_ids) == 3
    shutil.rmtree(root, ignore_errors=True)
