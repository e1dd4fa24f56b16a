"""The GROUNDED on-disk layout: paths, CSV headers, allowed values (thesis 6.4).

This module is the one documented place for the file names and column headers. The thesis does
not print CSV headers; the ones below are ours. Readers also accept header-less files with the
same column order, and LGPR frames stored as 369x11 instead of 11x369.

    runs.csv                                   RUNS_COLUMNS
    runs/run_0001/lgpr/frames.csv              LGPR_FRAMES_COLUMNS (+ optional LGPR_GPS_COLUMNS)
    runs/run_0001/lgpr/frames/{frame_id}.gpr   raw frame, CSV, 11 rows (channels) x 369 columns (depth), int8
    runs/run_0001/lgpr/frames/{frame_id}.gmr   same frame with the calibration mean removed
    runs/run_0001/gps/gps.csv                  GPS_COLUMNS (RTK ground truth, 100 Hz)
    runs/run_0001/odom/encoder.csv             ENCODER_COLUMNS
    runs/run_0001/odom/imu.csv                 IMU_COLUMNS
    runs/run_0001/odom/odom.csv                ODOM_COLUMNS
    runs/run_0001/camera/camera.csv            CAMERA_COLUMNS, frames/{frame_id}.png
    runs/run_0001/lidar/lidar.csv              LIDAR_COLUMNS, frames/{frame_id}.pcd (x, y, z, intensity)
    calibration/extrinsic/{vehicle_to_lgpr,vehicle_to_gps,vehicle_to_velodyne,velodyne_to_camera}.yaml
    calibration/intrinsic/camera.yaml, calibration/intrinsic/velodyne.xml

Extrinsic YAML files hold ``parent``, ``child``, ``translation: [x, y, z]`` (metres) and
``rotation: [qx, qy, qz, qw]``: the child frame's pose in the parent frame, so T_parent_child
maps child-frame points into the parent frame (see ``calibration.py``). The camera intrinsic YAML
follows the ROS camera_info layout (image_width, image_height, camera_matrix, distortion_model,
distortion_coefficients). Camera images are RGB arrays in memory (PNG on disk).

Timestamps are seconds on the GPS clock after synchronisation (thesis 6.5.3).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

# ---- allowed values (thesis Table 6.2) -------------------------------------------------------
ROAD_TYPES = ("urban", "rural", "highway")
WEATHERS = ("clear", "rain", "snow")
LANES = ("left", "center", "right", "changing")
DIRECTIONS = (-1, 1)  # -1 clockwise, 1 anticlockwise
SENSORS = ("lgpr", "gps", "odom", "camera", "lidar")
REQUIRED_SENSORS = ("lgpr", "gps", "odom")

# ---- CSV headers ----------------------------------------------------------------------------
RUNS_COLUMNS = (
    "run_id", "date", "road_type", "route_id", "weather", "direction", "lane", "length", "duration", "sensors",
)
LGPR_FRAMES_COLUMNS = ("frame_id", "timestamp")
#: Optional extra columns of lgpr/frames.csv: the LGPR unit's own (non-RTK) GPS fix per frame,
#: the coarse pose used to seed localization (thesis 5.4.2, 6.5.3).
LGPR_GPS_COLUMNS = ("lgpr_utm_x", "lgpr_utm_y", "lgpr_yaw")
GPS_COLUMNS = (
    "timestamp", "longitude", "latitude", "altitude", "utm_x", "utm_y", "utm_z",
    "qx", "qy", "qz", "qw", "vx", "vy", "vz", "roll_rate", "pitch_rate", "yaw_rate",
)
ENCODER_COLUMNS = ("timestamp", "left_distance", "right_distance")
IMU_COLUMNS = ("timestamp", "ax", "ay", "az", "wx", "wy", "wz", "qx", "qy", "qz", "qw")
ODOM_COLUMNS = ("timestamp", "x", "y", "z", "qx", "qy", "qz", "qw")
CAMERA_COLUMNS = ("frame_id", "timestamp")
LIDAR_COLUMNS = ("frame_id", "timestamp")

# ---- frame geometry -------------------------------------------------------------------------
NUM_CHANNELS = 11
NUM_DEPTH_BINS = 369
FRAME_SHAPE = (NUM_CHANNELS, NUM_DEPTH_BINS)

# ---- paths ----------------------------------------------------------------------------------
RUNS_CSV = "runs.csv"
RUNS_DIR = "runs"
CALIBRATION_DIR = "calibration"
EXTRINSIC_FILES = ("vehicle_to_lgpr", "vehicle_to_gps", "vehicle_to_velodyne", "velodyne_to_camera")
CAMERA_INTRINSIC = "calibration/intrinsic/camera.yaml"
VELODYNE_INTRINSIC = "calibration/intrinsic/velodyne.xml"


def run_dirname(run_id: int) -> str:
    return f"run_{int(run_id):04d}"


def run_path(root: Path | str, run_id: int) -> Path:
    return Path(root) / RUNS_DIR / run_dirname(run_id)


def lgpr_frame_path(run_dir: Path | str, frame_id: int, kind: str = "gmr") -> Path:
    """Path of one LGPR frame file; ``kind`` is 'gpr' (raw) or 'gmr' (mean removed)."""
    if kind not in ("gpr", "gmr"):
        raise ValueError(f"LGPR frame kind must be 'gpr' or 'gmr', got {kind!r}")
    return Path(run_dir) / "lgpr" / "frames" / f"{int(frame_id)}.{kind}"


def extrinsic_path(root: Path | str, name: str) -> Path:
    return Path(root) / CALIBRATION_DIR / "extrinsic" / f"{name}.yaml"


@dataclass(frozen=True)
class RunInfo:
    """One row of runs.csv (thesis Table 6.2). ``length`` is km, ``duration`` is s."""

    run_id: int
    date: str
    road_type: str
    route_id: int
    weather: str
    direction: int
    lane: str
    length: float
    duration: float
    sensors: tuple[str, ...] = REQUIRED_SENSORS

    @property
    def dirname(self) -> str:
        return run_dirname(self.run_id)

    def validate(self, where: str = "runs.csv") -> "RunInfo":
        """Raise ValueError naming the field and the expected form if a value is not allowed."""
        checks = (
            ("road_type", self.road_type, ROAD_TYPES),
            ("weather", self.weather, WEATHERS),
            ("lane", self.lane, LANES),
            ("direction", self.direction, DIRECTIONS),
        )
        for field, value, allowed in checks:
            if value not in allowed:
                raise ValueError(f"{where}: run {self.run_id}: field '{field}' is {value!r}, expected one of {allowed}")
        unknown = [s for s in self.sensors if s not in SENSORS]
        if unknown:
            raise ValueError(f"{where}: run {self.run_id}: field 'sensors' has unknown {unknown}, expected from {SENSORS}")
        missing = [s for s in REQUIRED_SENSORS if s not in self.sensors]
        if missing:
            raise ValueError(f"{where}: run {self.run_id}: field 'sensors' lacks required {missing}")
        return self

    def as_row(self) -> dict:
        row = dataclasses.asdict(self)
        row["sensors"] = ",".join(self.sensors)
        return row
