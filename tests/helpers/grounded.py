"""A tiny synthetic GROUNDED dataset written through the real writer, for the data-layer tests
(thesis 6.4): two runs on a known circle, every sensor in run 1, the required ones in run 2."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from src.data.grounded import layout
from src.data.grounded.layout import RunInfo
from src.data.grounded.writer import GroundedWriter
from src.geometry.rotations import quat_from_rpy
from src.geometry.utm import utm_to_lonlat

T0 = 1_600_000_000.0  # GPS-clock seconds
RADIUS, SPEED = 30.0, 10.0
CENTRE = (330_000.0, 4_710_000.0)
VELODYNE_XML = """<?xml version="1.0"?>
<boost_serialization><DB><points_><count>2</count>
<item><px><id_>1</id_><rotCorrection_>-1.5</rotCorrection_><vertCorrection_>-7.0</vertCorrection_></px></item>
<item><px><id_>0</id_><rotCorrection_>2.5</rotCorrection_><vertCorrection_>-2.0</vertCorrection_></px></item>
</points_></DB></boost_serialization>
"""


def truth(t):
    """Anticlockwise circle whose heading crosses +-pi about 0.9 s after T0."""
    theta = np.pi / 2 - 0.3 + SPEED / RADIUS * (np.asarray(t) - T0)
    x = CENTRE[0] + RADIUS * np.cos(theta)
    y = CENTRE[1] + RADIUS * np.sin(theta)
    z = 20.0 + 0.1 * np.sin(np.asarray(t) - T0)
    yaw = theta + np.pi / 2
    roll = 0.02 * np.sin(2.0 * (np.asarray(t) - T0))
    pitch = 0.01 * np.cos(3.0 * (np.asarray(t) - T0))
    return x, y, z, roll, pitch, yaw


def gps_rows(t):
    x, y, z, roll, pitch, yaw = truth(t)
    lon, lat = utm_to_lonlat(x, y, 32619)
    q = quat_from_rpy(roll, pitch, yaw)
    n = len(t)
    return np.column_stack([t, lon, lat, z + 30.0, x, y, z, q, np.full(n, SPEED), np.zeros((n, 4)),
                            np.full(n, SPEED / RADIUS)])


def make_info(run_id=1, weather="clear", lane="right", sensors=("lgpr", "gps", "odom", "camera", "lidar"), **kw):
    base = dict(run_id=run_id, date="2021-02-03", road_type="rural", route_id=7, weather=weather, direction=1,
                lane=lane, length=0.04, duration=4.0, sensors=tuple(sensors))
    base.update(kw)
    return RunInfo(**base)


def build_dataset(root: Path, n_frames: int = 300, seed: int = 0) -> dict:
    """Two runs: run 1 with every sensor and LGPR GPS columns, run 2 with the required sensors only."""
    rng = np.random.default_rng(seed)
    w = GroundedWriter(root)
    w.write_calibration(
        {"vehicle_to_lgpr": ([-1.2, 0.0, 0.32], [0, 0, 0, 1]),
         "vehicle_to_gps": ([0.1, 0.3, 1.5], [0, 0, 0, 1]),
         "vehicle_to_velodyne": ([1.0, 0.0, 1.9], list(quat_from_rpy(0, 0, 0.1)[0])),
         "velodyne_to_camera": ([0.5, 0.0, -0.4], [-0.5, 0.5, -0.5, 0.5])},
        camera_intrinsic={"image_width": 8, "image_height": 6, "distortion_model": "plumb_bob",
                          "camera_matrix": {"rows": 3, "cols": 3, "data": np.array([5.0, 0, 4, 0, 5, 3, 0, 0, 1])},
                          "distortion_coefficients": {"rows": 1, "cols": 5, "data": [0.1, 0, 0, 0, 0]}},
        velodyne_xml=VELODYNE_XML)
    t_gps = T0 + np.arange(401) * 0.01
    t_lgpr = T0 + 0.5 + np.arange(n_frames) / 126.0
    ids = 1000 + np.arange(n_frames)
    raw = rng.integers(-128, 128, size=(n_frames,) + layout.FRAME_SHAPE).astype(np.int8)
    gmr = (raw.astype(np.int16) - raw.mean(axis=0).astype(np.int16)).clip(-128, 127).astype(np.int8)
    x, y, _, _, _, yaw = truth(t_lgpr)
    lgpr_gps = np.column_stack([x + 1.5 + rng.normal(0, 0.05, n_frames), y - 0.7, yaw])
    gps = gps_rows(t_gps)
    encoder = np.column_stack([t_gps[::2], np.arange(201) * 0.2, np.arange(201) * 0.21])
    imu = np.column_stack([t_gps, rng.normal(size=(401, 6)), quat_from_rpy(*truth(t_gps)[3:])])
    odom = np.column_stack([t_gps, rng.normal(size=(401, 3)), quat_from_rpy(*truth(t_gps)[3:])])
    images = rng.integers(0, 256, size=(2, 6, 8, 3), dtype=np.uint8)
    clouds = [rng.normal(size=(50, 4)).astype(np.float32), np.zeros((0, 4), np.float32)]
    info1 = make_info(1)
    with w.open_run(info1) as run:
        half = n_frames // 2
        run.write_lgpr(ids[:half], t_lgpr[:half], raw[:half], gmr[:half], lgpr_gps[:half])
        run.write_lgpr(ids[half:], t_lgpr[half:], raw[half:], gmr[half:], lgpr_gps[half:])
        run.write_gps(gps)
        run.write_encoder(encoder)
        run.write_imu(imu)
        run.write_odom(odom)
        for k in range(2):
            run.write_camera(10 + k, T0 + 1.0 + k / 6.0, images[k])
            run.write_lidar(20 + k, T0 + 1.0 + k / 10.0, clouds[k])
    info2 = make_info(2, weather="snow", lane="left", sensors=("lgpr", "gps", "odom"), route_id=8, direction=-1)
    with w.open_run(info2) as run:
        run.write_lgpr(np.arange(20), t_lgpr[:20], raw[:20], gmr[:20])
        run.write_gps(gps)
        run.write_encoder(encoder)
    w.write_runs_csv([info2, info1])
    return dict(ids=ids, t_lgpr=t_lgpr, raw=raw, gmr=gmr, lgpr_gps=lgpr_gps, gps=gps, encoder=encoder, imu=imu,
                odom=odom, images=images, clouds=clouds, infos=[info1, info2])
