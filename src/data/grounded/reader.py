"""Lazy, validating reader for a GROUNDED dataset root (thesis 6.4, 6.5.4).

``GroundedDataset(root)`` parses runs.csv (Table 6.2; with or without header, sensors quoted or
not) and hands out ``RunReader`` objects. A run reader checks that every sensor runs.csv lists has
its directory, then reads each file only when asked, validating as it goes: strictly increasing
timestamps, finite values within the physical bounds of ``layout.COLUMN_BOUNDS``, integer frame
ids in [0, ``layout.MAX_FRAME_ID``], unit quaternions, frame shape and int8 range. Every problem
(also a directory in place of a file, bytes that are not UTF-8, a truncated point cloud) raises a
GroundedFormatError naming the file, line/field and the expected form (ARCHITECTURE.md "Errors
and safety").
"""

from __future__ import annotations

import csv
import io
from pathlib import Path
from typing import Iterable, Iterator

import numpy as np

from src.data.grounded import layout
from src.data.grounded.calibration import Calibration, load_calibration
from src.data.grounded.csvio import Table, read_lgpr_frame, read_table, read_text_file
from src.data.grounded.errors import GroundedFormatError
from src.utils.errors import MapliteError
from src.data.grounded.groundtruth import ground_truth_poses
from src.data.grounded.layout import RunInfo

_KIND_ALIASES = {"gmr": "gmr", "gpr": "gpr", "raw": "gpr"}


def frame_kind(kind: str) -> str:
    """'gmr' (mean removed) or 'gpr' (raw; 'raw' is accepted as an alias)."""
    try:
        return _KIND_ALIASES[kind]
    except KeyError:
        raise ValueError(f"LGPR frame kind must be 'gmr', 'gpr' or 'raw', got {kind!r}") from None


# ---- runs.csv ----------------------------------------------------------------------------------
def _parse_sensors(text: str) -> tuple[str, ...]:
    cleaned = text.strip().strip("[]()").replace(";", ",").replace("'", "").replace('"', "")
    return tuple(s.strip() for s in cleaned.replace(" ", ",").split(",") if s.strip())


def _convert(path, line, field, value: str, kind):
    try:
        if kind is int:
            f = float(value)
            if f != int(f):
                raise ValueError
            return int(f)
        return kind(value)
    except (ValueError, OverflowError):
        expected = "an integer" if kind is int else "a number"
        raise GroundedFormatError(path, f"value {value!r}", line=line, field=field, expected=expected) from None


def parse_runs_csv(path: Path | str) -> list[RunInfo]:
    path = Path(path)
    text = read_text_file(path, f"columns {layout.RUNS_COLUMNS}", missing="runs.csv is missing")
    reader = csv.reader(io.StringIO(text))
    try:
        rows = [(i + 1, r) for i, r in enumerate(reader) if any(c.strip() for c in r)]
    except csv.Error as e:
        raise GroundedFormatError(path, f"not readable as CSV ({e})", line=reader.line_num,
                                  expected=f"comma-separated rows {layout.RUNS_COLUMNS}") from None
    if not rows:
        raise GroundedFormatError(path, "file is empty", expected=f"columns {layout.RUNS_COLUMNS}")
    first = [c.strip() for c in rows[0][1]]
    if not _is_int(first[0]):  # header row
        missing = [c for c in layout.RUNS_COLUMNS if c not in first]
        if missing:
            raise GroundedFormatError(path, f"header {tuple(first)} lacks {missing}", line=rows[0][0],
                                      expected=f"columns {layout.RUNS_COLUMNS}")
        names, rows = first, rows[1:]
    else:
        names = list(layout.RUNS_COLUMNS)
    infos, seen = [], {}
    for line, row in rows:
        row = [c.strip() for c in row]
        if len(row) > len(names) and names[-1] == "sensors":
            row = row[:len(names) - 1] + [",".join(row[len(names) - 1:])]  # unquoted sensors list
        if len(row) != len(names):
            raise GroundedFormatError(path, f"row has {len(row)} values", line=line,
                                      expected=f"{len(names)} values {tuple(names)}")
        rec = dict(zip(names, row))
        info = RunInfo(
            run_id=_convert(path, line, "run_id", rec["run_id"], int),
            date=rec["date"],
            road_type=rec["road_type"].lower(),
            route_id=_convert(path, line, "route_id", rec["route_id"], int),
            weather=rec["weather"].lower(),
            direction=_convert(path, line, "direction", rec["direction"], int),
            lane=rec["lane"].lower(),
            length=_convert(path, line, "length", rec["length"], float),
            duration=_convert(path, line, "duration", rec["duration"], float),
            sensors=_parse_sensors(rec["sensors"]),
        )
        _validate_info(info, path, line)
        if info.run_id in seen:
            raise GroundedFormatError(path, f"run_id {info.run_id} repeats line {seen[info.run_id]}",
                                      line=line, field="run_id", expected="unique run ids")
        seen[info.run_id] = line
        infos.append(info)
    return infos


def _is_int(s: str) -> bool:
    try:
        int(float(s))
        return True
    except (ValueError, OverflowError):
        return False


def _validate_info(info: RunInfo, path, line) -> None:
    bad = info.problem()  # Table 6.2 values and the physical bounds, in layout
    if bad is not None:
        field, found, expected = bad
        raise GroundedFormatError(path, f"{field} {found}", line=line, field=field, expected=expected)


# ---- table validation --------------------------------------------------------------------------
def _line(table: Table, row: int) -> int:
    return table.line0 + int(row)


def check_finite(table: Table, columns: Iterable[str] | None = None) -> Table:
    cols = table.columns if columns is None else tuple(columns)
    sub = table.select(cols).array
    bad = ~np.isfinite(sub)
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise GroundedFormatError(table.source, f"value {float(sub[r, c])} (NaN/inf) in row", line=_line(table, r),
                                  field=cols[c], expected="finite numbers in every row")
    return table


def check_bounds(table: Table, bounds=None) -> Table:
    """Every column named in ``bounds`` (default ``layout.COLUMN_BOUNDS``) lies in its [low, high]."""
    bounds = layout.COLUMN_BOUNDS if bounds is None else bounds
    for col in table.columns:
        if col not in bounds:
            continue
        lo, hi, unit = bounds[col]
        v = table[col]
        bad = np.flatnonzero(~((v >= lo) & (v <= hi)))
        if bad.size:
            i = int(bad[0])
            raise GroundedFormatError(table.source, f"value {float(v[i])!r} is physically impossible", line=_line(table, i),
                                      field=col, expected=f"values in [{lo:g}, {hi:g}] {unit}")
    return table


def check_increasing(table: Table, column: str = "timestamp") -> Table:
    t = table[column]
    d = np.diff(t)
    bad = np.flatnonzero(~(d > 0))
    if bad.size:
        i = int(bad[0])
        kind = "duplicate" if t[i + 1] == t[i] else "decreasing"
        raise GroundedFormatError(table.source, f"{kind} {column} {float(t[i + 1])!r} after {float(t[i])!r}",
                                  line=_line(table, i + 1), field=column, expected=f"strictly increasing {column}")
    return table


def check_frame_ids(table: Table, column: str = "frame_id") -> Table:
    ids = table[column]
    nonint = np.flatnonzero(~((ids == np.round(ids)) & (ids >= 0) & (ids <= layout.MAX_FRAME_ID)))
    if nonint.size:
        i = int(nonint[0])
        raise GroundedFormatError(table.source, f"{column} {float(ids[i])!r}", line=_line(table, i), field=column,
                                  expected=f"non-negative integers up to {layout.MAX_FRAME_ID} (layout.MAX_FRAME_ID)")
    order = np.argsort(ids, kind="stable")
    dup = np.flatnonzero(np.diff(ids[order]) == 0)
    if dup.size:
        i = int(max(order[dup[0]], order[dup[0] + 1]))
        raise GroundedFormatError(table.source, f"duplicate {column} {int(ids[i])}", line=_line(table, i),
                                  field=column, expected=f"unique {column}s")
    return table


def check_quaternions(table: Table, names=("qx", "qy", "qz", "qw"), allow_zero: bool = False) -> Table:
    """Unit quaternions (norm within 1e-2 of 1); with ``allow_zero`` also all-zero rows (no orientation)."""
    q = table.select(names).array
    norm = np.linalg.norm(q, axis=1)
    ok = np.abs(norm - 1.0) <= 1e-2
    if allow_zero:
        ok |= norm == 0.0
    bad = np.flatnonzero(~ok)
    if bad.size:
        i = int(bad[0])
        raise GroundedFormatError(table.source, f"quaternion norm {norm[i]:.4f}", line=_line(table, i),
                                  field="qx,qy,qz,qw", expected="unit quaternions" + (" or all zeros" if allow_zero else ""))
    return table


# ---- run ---------------------------------------------------------------------------------------
class RunReader:
    """One run directory; every accessor reads lazily and caches the parsed tables."""

    def __init__(self, root: Path | str, info: RunInfo):
        self.root = Path(root)
        self.info = info
        self.dir = layout.run_path(self.root, info.run_id)
        if not self.dir.is_dir():
            raise GroundedFormatError(self.dir, f"run {info.run_id} listed in runs.csv has no directory",
                                      field="run_id", expected=f"{layout.RUNS_DIR}/{info.dirname}/")
        for sensor in info.sensors:
            if not (self.dir / sensor).is_dir():
                raise GroundedFormatError(self.dir / sensor, f"run {info.run_id}: sensor {sensor!r} listed in "
                                          f"runs.csv has no directory", field="sensors",
                                          expected=f"a directory {info.dirname}/{sensor}/ for every listed sensor")
        self._cache: dict = {}

    def __repr__(self) -> str:
        return f"RunReader({self.dir})"

    def _need(self, sensor: str) -> Path:
        if sensor not in self.info.sensors:
            raise GroundedFormatError(layout.RUNS_CSV, f"run {self.info.run_id} has no {sensor!r} data "
                                      f"(sensors {self.info.sensors})", field="sensors")
        return self.dir / sensor

    def _cached(self, key, load):
        if key not in self._cache:
            self._cache[key] = load()
        return self._cache[key]

    # -- LGPR --------------------------------------------------------------------------------
    def lgpr_index(self) -> Table:
        """frames.csv: frame_id, timestamp (+ lgpr_utm_x, lgpr_utm_y, lgpr_yaw when present)."""
        def load():
            t = read_table(self._need("lgpr") / "frames.csv", layout.LGPR_FRAMES_COLUMNS, layout.LGPR_GPS_COLUMNS)
            # The LGPR GPS (prior) columns have no "missing" value: NaN is refused like anywhere else.
            check_finite(t, layout.LGPR_FRAMES_COLUMNS + tuple(c for c in layout.LGPR_GPS_COLUMNS if c in t))
            check_frame_ids(t)
            check_bounds(t)
            return check_increasing(t)
        return self._cached("lgpr", load)

    def frame_path(self, frame_id: int, kind: str = "gmr") -> Path:
        try:
            return layout.lgpr_frame_path(self.dir, frame_id, frame_kind(kind))
        except ValueError:
            raise GroundedFormatError(self.dir / "lgpr" / "frames", f"frame id {frame_id!r}", field="frame_id",
                                      expected=f"an integer frame id in [0, {layout.MAX_FRAME_ID}]") from None

    def lgpr_frame(self, frame_id: int, kind: str = "gmr") -> np.ndarray:
        """(11, 369) int8 frame; kind 'gmr' (mean removed) or 'raw'/'gpr'."""
        return read_lgpr_frame(self.frame_path(frame_id, kind))

    def iter_lgpr_frames(self, kind: str = "gmr", frame_ids: Iterable[int] | None = None) -> Iterator[tuple[int, np.ndarray]]:
        """Yield (frame_id, frame) in frames.csv order (or the order of ``frame_ids``)."""
        kind = frame_kind(kind)
        ids = self.lgpr_index()["frame_id"].astype(np.int64) if frame_ids is None else frame_ids
        for fid in ids:
            yield int(fid), self.lgpr_frame(int(fid), kind)

    def lgpr_frames(self, frame_ids: Iterable[int] | None = None, kind: str = "gmr") -> np.ndarray:
        """Stack frames into (N, 11, 369) int8."""
        ids = list(self.lgpr_index()["frame_id"].astype(np.int64) if frame_ids is None else frame_ids)
        out = np.empty((len(ids),) + layout.FRAME_SHAPE, dtype=np.int8)
        for i, (_, f) in enumerate(self.iter_lgpr_frames(kind, ids)):
            out[i] = f
        return out

    # -- tables ------------------------------------------------------------------------------
    def _table(self, sensor: str, name: str, columns, quaternion: bool | str) -> Table:
        def load():
            t = read_table(self._need(sensor) / f"{name}.csv", columns)
            check_finite(t, columns)
            check_bounds(t)
            check_increasing(t)
            if quaternion:
                check_quaternions(t, allow_zero=quaternion == "or_zero")
            return t
        return self._cached(name, load)

    def gps(self) -> Table:
        return self._table("gps", "gps", layout.GPS_COLUMNS, True)

    def encoder(self) -> Table:
        return self._table("odom", "encoder", layout.ENCODER_COLUMNS, False)

    def imu(self) -> Table:
        # Orientation: unit quaternions, or all zeros (IMUs without an orientation estimate log zeros).
        return self._table("odom", "imu", layout.IMU_COLUMNS, "or_zero")

    def odom(self) -> Table:
        return self._table("odom", "odom", layout.ODOM_COLUMNS, True)

    def ground_truth(self, outside: str = "error") -> Table:
        """Per-frame pose (frame_id, timestamp, x, y, z, roll, pitch, yaw) from GPS; see groundtruth.py."""
        return self._cached(("gt", outside), lambda: ground_truth_poses(self.lgpr_index(), self.gps(), outside))

    # -- camera / lidar ----------------------------------------------------------------------
    def _index(self, sensor: str, columns) -> Table:
        def load():
            t = read_table(self._need(sensor) / f"{sensor}.csv", columns)
            check_finite(t)
            check_frame_ids(t)
            check_bounds(t)
            return check_increasing(t)
        return self._cached(sensor, load)

    def camera_index(self) -> Table:
        return self._index("camera", layout.CAMERA_COLUMNS)

    def camera_image(self, frame_id: int) -> np.ndarray:
        """RGB (H, W, 3) uint8 (grey images come back as (H, W))."""
        import cv2

        path = self._need("camera") / "frames" / f"{self._frame_id(frame_id, 'camera')}.png"
        img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if img is None:
            raise GroundedFormatError(path, "image is missing or unreadable", expected="a PNG per camera.csv frame_id")
        if img.ndim == 3:
            img = cv2.cvtColor(img, cv2.COLOR_BGRA2RGB if img.shape[2] == 4 else cv2.COLOR_BGR2RGB)
        return img

    def lidar_index(self) -> Table:
        return self._index("lidar", layout.LIDAR_COLUMNS)

    def lidar_points(self, frame_id: int) -> np.ndarray:
        """(P, 4) float32 x, y, z, intensity in the Velodyne frame.

        NaN points (organised clouds mark non-returns so) pass; inf or coordinates beyond
        ``layout.MAX_LIDAR_COORD_M`` do not. The PCD reader (src/data/lidar/pcd.py) refuses a file
        whose data does not match its header (truncated, padded, bad compressed sizes) with a
        LidarFormatError naming the file; other parser errors come out as a GroundedFormatError.
        """
        from src.data.lidar.pcd import read_pcd_points

        fid = self._frame_id(frame_id, "lidar")
        path = self._need("lidar") / "frames" / f"{fid}.pcd"
        form = "a PCD per lidar.csv frame_id with fields x y z intensity"
        if not path.exists():
            raise GroundedFormatError(path, "point cloud is missing", expected=form)
        if not path.is_file():
            raise GroundedFormatError(path, "is not a regular file", expected=form)
        try:
            pts = read_pcd_points(path, ("x", "y", "z", "intensity"))
        except MapliteError:
            raise
        except Exception as e:  # noqa: BLE001 - numpy / lzf decoding raise assorted types
            raise GroundedFormatError(path, f"unreadable PCD ({type(e).__name__}: {e})", expected=form) from None
        xyz = pts[:, :3]
        bad = np.isinf(pts).any(axis=1) | (np.abs(np.nan_to_num(xyz)) > layout.MAX_LIDAR_COORD_M).any(axis=1)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise GroundedFormatError(path, f"point {i} is {pts[i].tolist()}", field="x,y,z",
                                      expected=f"coordinates within {layout.MAX_LIDAR_COORD_M:g} m (NaN for a non-return)")
        return pts

    def _frame_id(self, frame_id, sensor: str) -> int:
        try:
            return layout.frame_id_int(frame_id)
        except ValueError:
            raise GroundedFormatError(self.dir / sensor / "frames", f"frame id {frame_id!r}", field="frame_id",
                                      expected=f"an integer frame id in [0, {layout.MAX_FRAME_ID}]") from None


# ---- dataset -----------------------------------------------------------------------------------
def _as_set(field: str, value, allowed) -> set | None:
    if value is None:
        return None
    values = {value} if isinstance(value, (str, int, np.integer)) else set(value)
    unknown = [v for v in values if v not in allowed]
    if unknown:
        raise ValueError(f"select: field '{field}' has unknown values {sorted(map(str, unknown))}; "
                         f"allowed values are {tuple(allowed)}")
    return values


class GroundedDataset:
    """A GROUNDED dataset root: runs.csv + runs/ + calibration/."""

    def __init__(self, root: Path | str):
        self.root = Path(root)
        self.runs: list[RunInfo] = parse_runs_csv(self.root / layout.RUNS_CSV)
        self._by_id = {info.run_id: info for info in self.runs}
        self._calibration: Calibration | None = None

    def __len__(self) -> int:
        return len(self.runs)

    def __repr__(self) -> str:
        return f"GroundedDataset({self.root}, {len(self.runs)} runs)"

    @property
    def run_ids(self) -> list[int]:
        return [i.run_id for i in self.runs]

    def info(self, run_id: int) -> RunInfo:
        try:
            return self._by_id[int(run_id)]
        except KeyError:
            raise KeyError(f"run {run_id} is not in {self.root / layout.RUNS_CSV}; known runs {self.run_ids}") from None

    def run(self, run_id: int | RunInfo) -> RunReader:
        rid = run_id.run_id if isinstance(run_id, RunInfo) else run_id
        return RunReader(self.root, self.info(rid))

    def select(self, weather=None, route_id=None, lane=None, direction=None, road_type=None) -> list[RunInfo]:
        """Runs matching every given field (each None, a value or a collection of values)."""
        filters = {
            "weather": _as_set("weather", weather, layout.WEATHERS),
            "route_id": _as_set("route_id", route_id, sorted({i.route_id for i in self.runs})),
            "lane": _as_set("lane", lane, layout.LANES),
            "direction": _as_set("direction", direction, layout.DIRECTIONS),
            "road_type": _as_set("road_type", road_type, layout.ROAD_TYPES),
        }
        return [info for info in self.runs
                if all(allowed is None or getattr(info, f) in allowed for f, allowed in filters.items())]

    def calibration(self) -> Calibration:
        if self._calibration is None:
            self._calibration = load_calibration(self.root)
        return self._calibration
