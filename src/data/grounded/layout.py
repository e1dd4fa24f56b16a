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

Physical bounds (below, "physical bounds"): hard limits outside which a value cannot be right
(NaN, inf, 1e300 coordinates, a negative run length, nanosecond timestamps). They are ours, not
the thesis's, chosen far outside anything a road vehicle records, and live only here. No column
has a "missing" encoding: NaN is refused everywhere, also in the optional LGPR GPS columns (a run
without the LGPR unit's fix omits those three columns altogether).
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

# ---- physical bounds (ours: hard limits; see the module docstring) --------------------------
MAX_RUN_ID = 10**6                  # ours: run directories are run_0001 ... ; a million runs is beyond any campaign
MAX_ROUTE_ID = 10**6                # ours: same
MAX_RUN_LENGTH_KM = 1000.0          # ours: one recorded drive; the thesis's runs are a few km (6.2)
MAX_RUN_DURATION_S = 7 * 86400.0    # ours: one week of continuous recording
DATE_FORMATS = ("%Y-%m-%d", "%Y/%m/%d", "%Y%m%d", "%m/%d/%Y", "%Y-%m-%dT%H:%M:%S", "%Y-%m-%d %H:%M:%S")
DATE_YEARS = (1980, 2100)           # ours: GPS time starts 1980; later is a typo
#: Frame ids are parsed as float64, exact up to 2**53; larger ones (1e20) would wrap in int64.
MAX_FRAME_ID = 2**53                # ours: far inside int64, the range of exact float64 integers
#: (low, high, unit) per column name, applied to every table that has the column.
COLUMN_BOUNDS = {
    "timestamp": (-1e10, 1e10, "s (GPS clock; 1e10 s is year 2286, nanosecond stamps are refused)"),
    "longitude": (-180.0, 180.0, "degrees"),
    "latitude": (-90.0, 90.0, "degrees"),
    "altitude": (-1000.0, 10000.0, "m (roads lie between the Dead Sea and 6 km)"),
    "utm_z": (-1000.0, 10000.0, "m (roads lie between the Dead Sea and 6 km)"),
    "utm_x": (-1e7, 1e7, "m (UTM eastings and northings are below 10,000 km)"),
    "utm_y": (-1e7, 1e7, "m (UTM eastings and northings are below 10,000 km)"),
    "lgpr_utm_x": (-1e7, 1e7, "m (UTM eastings and northings are below 10,000 km)"),
    "lgpr_utm_y": (-1e7, 1e7, "m (UTM eastings and northings are below 10,000 km)"),
    "lgpr_yaw": (-1e4, 1e4, "rad (also unwrapped headings of long drives)"),
    "qx": (-1.01, 1.01, "(a quaternion component)"),
    "qy": (-1.01, 1.01, "(a quaternion component)"),
    "qz": (-1.01, 1.01, "(a quaternion component)"),
    "qw": (-1.01, 1.01, "(a quaternion component)"),
    "vx": (-100.0, 100.0, "m/s (360 km/h)"),
    "vy": (-100.0, 100.0, "m/s (360 km/h)"),
    "vz": (-100.0, 100.0, "m/s (360 km/h)"),
    "roll_rate": (-50.0, 50.0, "rad/s (IMU gyros saturate near 35 rad/s)"),
    "pitch_rate": (-50.0, 50.0, "rad/s (IMU gyros saturate near 35 rad/s)"),
    "yaw_rate": (-50.0, 50.0, "rad/s (IMU gyros saturate near 35 rad/s)"),
    "wx": (-50.0, 50.0, "rad/s (IMU gyros saturate near 35 rad/s)"),
    "wy": (-50.0, 50.0, "rad/s (IMU gyros saturate near 35 rad/s)"),
    "wz": (-50.0, 50.0, "rad/s (IMU gyros saturate near 35 rad/s)"),
    "ax": (-1000.0, 1000.0, "m/s^2 (100 g; vehicle IMUs saturate at 16 g)"),
    "ay": (-1000.0, 1000.0, "m/s^2 (100 g; vehicle IMUs saturate at 16 g)"),
    "az": (-1000.0, 1000.0, "m/s^2 (100 g; vehicle IMUs saturate at 16 g)"),
    "left_distance": (-1e7, 1e7, "m (10,000 km of wheel travel)"),
    "right_distance": (-1e7, 1e7, "m (10,000 km of wheel travel)"),
    "x": (-1e6, 1e6, "m from the start frame (MAX_RUN_LENGTH_KM)"),
    "y": (-1e6, 1e6, "m from the start frame (MAX_RUN_LENGTH_KM)"),
    "z": (-1e6, 1e6, "m from the start frame (MAX_RUN_LENGTH_KM)"),
}
MAX_EXTRINSIC_TRANSLATION_M = 100.0  # ours: sensors of one vehicle sit metres apart
MAX_FOCAL_PX = 1e6                   # ours: a 100 mm lens on 0.1 um pixels
MAX_IMAGE_SIDE_PX = 100_000          # ours
#: velodyne.xml: every <px> must carry these (db.xml names without the trailing '_').
VELODYNE_REQUIRED = ("id", "rotCorrection", "vertCorrection")
VELODYNE_BOUNDS = {"rotCorrection": (-360.0, 360.0), "vertCorrection": (-90.0, 90.0)}  # degrees
VELODYNE_MAX_ABS = 1e6              # ours: any other correction (cm, ratios) beyond this is damage
MAX_LIDAR_COORD_M = 10_000.0        # ours: Velodyne ranges end near 200 m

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


def parse_date(text: str):
    """The ``datetime`` of a runs.csv date in one of DATE_FORMATS within DATE_YEARS, else None."""
    from datetime import datetime

    for fmt in DATE_FORMATS:
        try:
            d = datetime.strptime(str(text).strip(), fmt)
        except ValueError:
            continue
        return d if DATE_YEARS[0] <= d.year <= DATE_YEARS[1] else None
    return None


def run_dirname(run_id: int) -> str:
    return f"run_{int(run_id):04d}"


def run_path(root: Path | str, run_id: int) -> Path:
    return Path(root) / RUNS_DIR / run_dirname(run_id)


def frame_id_int(frame_id, where="frame_id") -> int:
    """``frame_id`` as a Python int; ValueError unless it is an integer in [0, MAX_FRAME_ID]."""
    try:
        ok = float(frame_id) == int(frame_id) and 0 <= int(frame_id) <= MAX_FRAME_ID
    except (TypeError, ValueError, OverflowError):
        ok = False
    if not ok:
        raise ValueError(f"{where}: frame id {frame_id!r}; expected an integer in [0, {MAX_FRAME_ID}]")
    return int(frame_id)


def lgpr_frame_path(run_dir: Path | str, frame_id: int, kind: str = "gmr") -> Path:
    """Path of one LGPR frame file; ``kind`` is 'gpr' (raw) or 'gmr' (mean removed)."""
    if kind not in ("gpr", "gmr"):
        raise ValueError(f"LGPR frame kind must be 'gpr' or 'gmr', got {kind!r}")
    return Path(run_dir) / "lgpr" / "frames" / f"{frame_id_int(frame_id)}.{kind}"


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

    def problem(self) -> tuple[str, str, str] | None:
        """(field, what was found, the expected form) of the first value runs.csv does not allow
        (Table 6.2 and the physical bounds above), or None."""
        checks = (
            ("road_type", self.road_type, ROAD_TYPES),
            ("weather", self.weather, WEATHERS),
            ("lane", self.lane, LANES),
            ("direction", self.direction, DIRECTIONS),
        )
        for field, value, allowed in checks:
            if value not in allowed:
                return field, f"is {value!r}", f"one of {allowed}"
        unknown = [s for s in self.sensors if s not in SENSORS]
        if unknown:
            return "sensors", f"has unknown {unknown}", f"names from {SENSORS}"
        missing = [s for s in REQUIRED_SENSORS if s not in self.sensors]
        if missing:
            return "sensors", f"lacks required {missing}", f"at least {REQUIRED_SENSORS}"
        for field, value, hi in (("run_id", self.run_id, MAX_RUN_ID), ("route_id", self.route_id, MAX_ROUTE_ID)):
            if not 0 <= value <= hi:
                return field, f"is {value!r}", f"an integer in [0, {hi}]"
        for field, value, hi, unit in (("length", self.length, MAX_RUN_LENGTH_KM, "km"),
                                       ("duration", self.duration, MAX_RUN_DURATION_S, "s")):
            if not 0 < value <= hi:  # also refuses NaN
                return field, f"is {value!r}", f"a positive finite {unit} value up to {hi:g}"
        if parse_date(self.date) is None:
            return ("date", f"is {self.date!r}", f"a date in {DATE_YEARS[0]}..{DATE_YEARS[1]} such as 2020-01-31 "
                    "(YYYY-MM-DD, YYYY/MM/DD, YYYYMMDD or MM/DD/YYYY, optionally with a time)")
        return None

    def validate(self, where: str = "runs.csv") -> "RunInfo":
        """Raise ValueError naming the field and the expected form if a value is not allowed."""
        bad = self.problem()
        if bad is not None:
            field, found, expected = bad
            raise ValueError(f"{where}: run {self.run_id}: field '{field}' {found}, expected {expected}")
        return self

    def as_row(self) -> dict:
        row = dataclasses.asdict(self)
        row["sensors"] = ",".join(self.sensors)
        return row
