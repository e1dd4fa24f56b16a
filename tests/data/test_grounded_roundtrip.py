"""GROUNDED writer -> reader -> packer round trips on a tiny synthetic dataset (thesis 6.4, 5.6.3;
the dataset: tests/helpers/grounded.py)."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis.extra.numpy import arrays

from src.data.grounded import layout
from src.data.grounded.csvio import format_frames, parse_frame
from src.data.grounded.packer import open_packed, pack_run
from src.data.grounded.reader import GroundedDataset
from src.data.grounded.writer import GroundedWriter
from src.geometry.angles import angle_diff
from src.geometry.rotations import quat_from_rpy
from tests.helpers.grounded import T0, build_dataset, make_info, truth


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    root = tmp_path_factory.mktemp("grounded")
    return root, build_dataset(root)


@pytest.fixture
def copy(built, tmp_path):
    """A private copy of the built dataset for tests that modify files."""
    root, truth_ = built
    dst = tmp_path / "ds"
    shutil.copytree(root, dst)
    return dst, truth_


def test_runs_csv_round_trip(built):
    root, t = built
    ds = GroundedDataset(root)
    assert ds.runs == sorted(t["infos"], key=lambda i: i.run_id)
    assert '"lgpr,gps,odom,camera,lidar"' in (root / "runs.csv").read_text()
    assert not any(p.name.startswith(".") for p in (root / "runs").iterdir())  # no partial run dirs left


def test_frames_and_tables_round_trip(built):
    root, t = built
    r = GroundedDataset(root).run(1)
    idx = r.lgpr_index()
    assert idx.columns == layout.LGPR_FRAMES_COLUMNS + layout.LGPR_GPS_COLUMNS
    np.testing.assert_array_equal(idx["frame_id"], t["ids"])
    np.testing.assert_array_equal(idx["timestamp"], t["t_lgpr"])
    np.testing.assert_array_equal(idx.select(layout.LGPR_GPS_COLUMNS).array, t["lgpr_gps"])
    np.testing.assert_array_equal(r.lgpr_frames(kind="raw"), t["raw"])
    np.testing.assert_array_equal(r.lgpr_frames(kind="gmr"), t["gmr"])
    fid, frame = next(r.iter_lgpr_frames("gpr", [1005]))
    assert fid == 1005 and frame.dtype == np.int8 and frame.shape == (11, 369)
    np.testing.assert_array_equal(frame, t["raw"][5])
    np.testing.assert_array_equal(r.gps().array, t["gps"])
    np.testing.assert_array_equal(r.gps()["utm_y"], t["gps"][:, 5])
    np.testing.assert_array_equal(r.encoder().array, t["encoder"])
    np.testing.assert_array_equal(r.imu().array, t["imu"])
    np.testing.assert_array_equal(r.odom().array, t["odom"])
    r2 = GroundedDataset(root).run(2)
    assert r2.lgpr_index().columns == layout.LGPR_FRAMES_COLUMNS
    assert len(r2.lgpr_index()) == 20


def test_ground_truth_interpolates_across_pi(built):
    root, t = built
    gt = GroundedDataset(root).run(1).ground_truth()
    assert gt.columns == ("frame_id", "timestamp", "x", "y", "z", "roll", "pitch", "yaw")
    x, y, z, roll, pitch, yaw = truth(t["t_lgpr"])
    assert gt["yaw"].max() > 3.0 and gt["yaw"].min() < -3.0  # the run crosses the seam
    assert np.abs(angle_diff(gt["yaw"], yaw)).max() < 1e-4
    assert np.abs(gt["roll"] - roll).max() < 1e-4 and np.abs(gt["pitch"] - pitch).max() < 1e-4
    # Linear interpolation of a 30 m circle at 100 Hz: chord sag <= R (1 - cos(dtheta / 2)) ~ 4 um.
    assert np.hypot(gt["x"] - x, gt["y"] - y).max() < 1e-4
    assert np.abs(gt["z"] - z).max() < 1e-4


def test_pack_round_trip_identical(built, tmp_path, monkeypatch):
    root, t = built
    ds = GroundedDataset(root)
    packed = pack_run(ds, 1, tmp_path / "pack", kinds=("gmr", "raw"), chunk_frames=128)
    assert isinstance(packed.frames("gmr"), np.memmap)
    np.testing.assert_array_equal(packed.frames("gmr"), t["gmr"])
    np.testing.assert_array_equal(packed.frames("raw"), t["raw"])
    gt = ds.run(1).ground_truth()
    assert packed.poses.columns == gt.columns + layout.LGPR_GPS_COLUMNS
    np.testing.assert_array_equal(packed.poses.select(gt.columns).array, gt.array)
    np.testing.assert_array_equal(packed.poses.select(layout.LGPR_GPS_COLUMNS).array, t["lgpr_gps"])
    np.testing.assert_array_equal(packed.frame_ids, t["ids"])
    assert packed.info == t["infos"][0]
    reopened = open_packed(tmp_path / "pack", verify=True)
    assert reopened.poses.equals(packed.poses)
    # A second pack_run of an up-to-date pack parses nothing.
    import src.data.grounded.packer as packer
    monkeypatch.setattr(packer, "_parse_chunk", lambda *a: pytest.fail("re-parsed a complete pack"))
    assert pack_run(root, 1, tmp_path / "pack", kinds=("gmr", "raw"), chunk_frames=128).poses.equals(packed.poses)


def test_header_less_csvs_and_transposed_frames(copy):
    root, t = copy
    run_dir = root / "runs" / "run_0001"
    for rel in ("gps/gps.csv", "lgpr/frames.csv", "odom/imu.csv"):
        p = run_dir / rel
        p.write_text("".join(p.read_text().splitlines(keepends=True)[1:]))
    runs = (root / "runs.csv").read_text().splitlines()[1:]
    (root / "runs.csv").write_text("\n".join(runs) + "\n")
    frame_file = run_dir / "lgpr" / "frames" / "1007.gmr"
    frame_file.write_text("\n".join(",".join(str(v) for v in row) for row in t["gmr"][7].T) + "\n")
    ds = GroundedDataset(root)
    assert ds.runs == sorted(t["infos"], key=lambda i: i.run_id)
    r = ds.run(1)
    np.testing.assert_array_equal(r.gps().array, t["gps"])
    np.testing.assert_array_equal(r.imu().array, t["imu"])
    assert r.lgpr_index().columns == layout.LGPR_FRAMES_COLUMNS + layout.LGPR_GPS_COLUMNS
    np.testing.assert_array_equal(r.lgpr_index()["timestamp"], t["t_lgpr"])
    np.testing.assert_array_equal(r.lgpr_frame(1007), t["gmr"][7])


def test_runs_csv_variants(tmp_path):
    (tmp_path / "runs.csv").write_text(
        "run_id,date,road_type,route_id,weather,direction,lane,length,duration,sensors\n"
        "3,2020-01-01,highway,2,Rain,-1,center,10.5,600,lgpr,gps,odom\n"      # unquoted sensors
        "4,2020-01-02,urban,2,snow,1,changing,1.0,60.0,\"[lgpr, gps, odom, lidar]\"\n")
    ds = GroundedDataset(tmp_path)
    assert [r.sensors for r in ds.runs] == [("lgpr", "gps", "odom"), ("lgpr", "gps", "odom", "lidar")]
    assert ds.runs[0].weather == "rain" and ds.runs[0].direction == -1 and ds.runs[0].length == 10.5


def test_select(built):
    root, _ = built
    ds = GroundedDataset(root)
    assert [r.run_id for r in ds.select(weather="clear")] == [1]
    assert [r.run_id for r in ds.select(weather=("clear", "snow"), direction=[-1])] == [2]
    assert [r.run_id for r in ds.select(route_id=7, lane="right", road_type="rural")] == [1]
    assert len(ds.select()) == 2
    with pytest.raises(ValueError, match=r"weather.*fog.*\('clear', 'rain', 'snow'\)"):
        ds.select(weather="fog")
    with pytest.raises(ValueError, match="route_id.*99"):
        ds.select(route_id=99)
    with pytest.raises(KeyError, match="run 5"):
        ds.run(5)


def test_camera_and_lidar_round_trip(built):
    root, t = built
    r = GroundedDataset(root).run(1)
    np.testing.assert_array_equal(r.camera_index()["frame_id"], [10, 11])
    np.testing.assert_array_equal(r.camera_image(11), t["images"][1])
    np.testing.assert_array_equal(r.lidar_index()["frame_id"], [20, 21])
    pts = r.lidar_points(20)
    assert pts.dtype == np.float32 and pts.shape == (50, 4)
    np.testing.assert_array_equal(pts, t["clouds"][0])
    assert r.lidar_points(21).shape == (0, 4)  # an empty scan survives the round trip


def test_calibration_round_trip(built):
    root, _ = built
    cal = GroundedDataset(root).calibration()
    assert set(cal.extrinsics) == set(layout.EXTRINSIC_FILES)
    e = cal.extrinsic("vehicle_to_lgpr")
    assert (e.parent, e.child) == ("vehicle", "lgpr")
    np.testing.assert_allclose(cal.matrix("vehicle_to_lgpr")[:3, 3], [-1.2, 0.0, 0.32])
    T = cal.transform("vehicle", "camera")
    np.testing.assert_allclose(T, cal.matrix("vehicle_to_velodyne") @ cal.matrix("velodyne_to_camera"))
    np.testing.assert_allclose(cal.transform("camera", "vehicle") @ T, np.eye(4), atol=1e-12)
    np.testing.assert_allclose(cal.camera_matrix(), [[5, 0, 4], [0, 5, 3], [0, 0, 1]])
    assert cal.camera["distortion_model"] == "plumb_bob"
    np.testing.assert_allclose(cal.laser_vertical_angles(), np.deg2rad([-2.0, -7.0]))


def test_failed_run_leaves_nothing_and_existing_run_is_kept(copy):
    root, t = copy
    w = GroundedWriter(root)
    info = make_info(3, sensors=("lgpr", "gps", "odom"))
    with pytest.raises(RuntimeError):
        with w.open_run(info) as run:
            run.write_lgpr([0], [T0], t["raw"][:1], t["gmr"][:1])
            raise RuntimeError("simulator crashed")
    assert sorted(p.name for p in (root / "runs").iterdir()) == ["run_0001", "run_0002"]
    with pytest.raises(FileExistsError):
        w.open_run(make_info(2, sensors=("lgpr", "gps", "odom")))
    with w.open_run(make_info(2, sensors=("lgpr", "gps", "odom")), overwrite=True) as run:
        run.write_lgpr([5], [T0 + 1], t["raw"][:1], t["gmr"][:1])
        run.write_gps(t["gps"])
        run.write_odom(t["odom"])
    r = GroundedDataset(root).run(2)
    np.testing.assert_array_equal(r.lgpr_index()["frame_id"], [5])
    assert sorted(p.name for p in (root / "runs").iterdir()) == ["run_0001", "run_0002"]


@settings(max_examples=20, deadline=None)
@given(arrays(np.int8, (3,) + layout.FRAME_SHAPE))
def test_frame_format_parse_round_trip(frames):
    blobs = format_frames(frames)
    assert blobs[0].count(b"\n") == layout.NUM_CHANNELS
    for blob, frame in zip(blobs, frames):
        np.testing.assert_array_equal(parse_frame(blob), frame)


def test_crlf_bom_and_table_access(tmp_path):
    from src.data.grounded.csvio import read_table

    p = tmp_path / "encoder.csv"
    p.write_bytes(b"\xef\xbb\xbftimestamp,left_distance,right_distance\r\n1.5,0.25,0.5\r\n2.5,1e-3,-0.0\r\n")
    t = read_table(p, layout.ENCODER_COLUMNS)
    assert t.columns == layout.ENCODER_COLUMNS and len(t) == 2 and list(t) == list(layout.ENCODER_COLUMNS)
    np.testing.assert_array_equal(t.array, [[1.5, 0.25, 0.5], [2.5, 1e-3, -0.0]])
    assert t[1]["left_distance"].tolist() == [1e-3] and t[1].line0 == 3
    frame = np.arange(-100, 269).astype(np.int8)[None, :].repeat(11, axis=0)
    blob = format_frames(frame)[0]
    assert blob.splitlines()[0].startswith(b"-100,-99,") and blob.endswith(b"\n")
    np.testing.assert_array_equal(parse_frame(blob.replace(b"\n", b"\r\n") + b"\r\n\r\n"), frame)


def test_ground_truth_midpoint_across_pi_known_answer():
    from src.data.grounded.csvio import Table
    from src.data.grounded.groundtruth import ground_truth_poses

    yaw = np.deg2rad([179.0, -179.0])
    gps = np.zeros((2, len(layout.GPS_COLUMNS)))
    gps[:, 0] = [0.0, 0.01]
    gps[:, 4] = [0.0, 1.0]
    gps[:, 7:11] = quat_from_rpy([0.0, 0.0], [0.0, 0.0], yaw)
    frames = Table(layout.LGPR_FRAMES_COLUMNS, [[7, 0.005], [8, 0.0075]])
    gt = ground_truth_poses(frames, Table(layout.GPS_COLUMNS, gps))
    np.testing.assert_allclose(np.abs(gt["yaw"][0]), np.pi, atol=1e-9)  # not 0: the short way round
    np.testing.assert_allclose(angle_diff(gt["yaw"][1], np.deg2rad(-179.5)), 0.0, atol=1e-9)
    np.testing.assert_allclose(gt["x"], [0.5, 0.75])
    np.testing.assert_array_equal(gt["frame_id"], [7, 8])
