"""Write a dataset in the GROUNDED layout (thesis 6.4; paths and headers in ``layout``).

The simulator writes through this module so synthetic data has exactly the on-disk form of the
real dataset (ARCHITECTURE.md "Data flow": synthetic data never bypasses the readers).

Atomicity: a run is assembled in a hidden sibling directory ``runs/.run_XXXX.partial-*`` and
renamed to ``runs/run_XXXX`` only when its context exits cleanly, after the index CSVs have been
written; a run whose context raised leaves nothing behind. runs.csv and calibration files are
written via a temporary file + ``os.replace``. Several processes may write different runs into
the same root concurrently; only one process should write runs.csv. A killed process can leave a
``.run_XXXX.partial-*`` directory; readers never look at it and it is safe to delete.

``overwrite=True`` publishes in two renames (old run -> ``.run_XXXX.old-*``, new -> ``run_XXXX``).
A process killed between them would leave the run missing, so ``recover_interrupted_runs`` (run
by ``GroundedWriter``, ``RunWriter`` and ``pack_run`` on every open) puts the ``.old-*`` copy back
when the run is missing, deletes it when the new run made it, and discards the ``.partial-*``
directories of dead writers. The directory names carry the writer's process id; a live writer's
directories are never touched.
"""

from __future__ import annotations

import csv
import io
import os
import re
import shutil
import uuid
import warnings
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
import yaml

from src.data.grounded import layout
from src.data.grounded.csvio import check_frames, format_table, write_lgpr_frames
from src.data.grounded.errors import GroundedFormatError
from src.data.grounded.layout import RunInfo
from src.utils.atomic import atomic_write_bytes

_ODOM_FILES = {"encoder": layout.ENCODER_COLUMNS, "imu": layout.IMU_COLUMNS, "odom": layout.ODOM_COLUMNS}


def _plain(obj):
    """numpy -> plain Python for YAML."""
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Mapping):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    return obj


def runs_csv_bytes(infos: Sequence[RunInfo]) -> bytes:
    """runs.csv content: header + one validated row per run, sorted by run_id, sensors quoted."""
    infos = sorted((info.validate() for info in infos), key=lambda i: i.run_id)
    ids = [i.run_id for i in infos]
    dup = sorted({r for r in ids if ids.count(r) > 1})
    if dup:
        raise ValueError(f"runs.csv: duplicate run_id {dup}")
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(layout.RUNS_COLUMNS)
    for info in infos:
        row = info.as_row()
        w.writerow([row["run_id"], row["date"], row["road_type"], row["route_id"], row["weather"],
                    row["direction"], row["lane"], repr(float(row["length"])), repr(float(row["duration"])),
                    row["sensors"]])
    return buf.getvalue().encode()


_WORK_DIR = re.compile(r"^\.(?P<run>[^/]+)\.(?P<kind>partial|old)-(?P<pid>\d+)-[0-9a-f]+$")


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    return True


def recover_interrupted_runs(root: Path | str) -> list[str]:
    """Finish what a killed writer left under ``root/runs``; returns what was done, one line each.

    A ``.run_XXXX.old-*`` directory of a dead writer is renamed back to ``run_XXXX`` when that run
    is missing (killed between the two renames of ``overwrite=True``), else deleted (killed after
    the new run was published). A dead writer's ``.run_XXXX.partial-*`` is deleted: it was never
    published. A read-only dataset is left as it is (with a warning).
    """
    runs = Path(root) / layout.RUNS_DIR
    if not runs.is_dir():
        return []
    found = []
    for d in runs.iterdir():
        m = _WORK_DIR.match(d.name)
        if m and d.is_dir() and not _pid_alive(int(m["pid"])):
            found.append((m["kind"], m["run"], d))
    done: list[str] = []
    # olds first, newest first: the newest old copy is the last complete version of its run
    found.sort(key=lambda f: (f[0] != "old", -_mtime(f[2])))
    for kind, run, d in found:
        final = runs / run
        try:
            if kind == "old" and not final.exists():
                os.replace(d, final)
                done.append(f"restored {final} from {d.name}")
            else:
                shutil.rmtree(d)
                done.append(f"removed {d}")
        except FileNotFoundError:  # another process recovered it first
            continue
        except OSError as err:
            warnings.warn(f"{d}: left by an interrupted writer and not recoverable here ({err})", stacklevel=2)
    return done


def _mtime(path: Path) -> float:
    try:
        return path.stat().st_mtime
    except OSError:
        return 0.0


class GroundedWriter:
    """Writer for one dataset root (creates ``root/runs`` and ``root/calibration``)."""

    def __init__(self, root: Path | str):
        self.root = Path(root)
        (self.root / layout.RUNS_DIR).mkdir(parents=True, exist_ok=True)
        (self.root / layout.CALIBRATION_DIR).mkdir(parents=True, exist_ok=True)
        recover_interrupted_runs(self.root)

    # -- calibration (thesis 6.5.4) ---------------------------------------------------------
    def write_calibration(self, extrinsics: Mapping[str, tuple], camera_intrinsic: dict | None = None,
                          velodyne_xml: str | None = None) -> None:
        """Write extrinsic YAMLs (name -> (translation xyz, quaternion qx,qy,qz,qw)) and intrinsics.

        ``name`` is one of ``layout.EXTRINSIC_FILES``, 'parent_to_child'; the transform is the
        child frame's pose in the parent frame (maps child-frame points into the parent frame).
        """
        for name, value in extrinsics.items():
            if name not in layout.EXTRINSIC_FILES:
                raise ValueError(f"extrinsic {name!r} unknown; expected one of {layout.EXTRINSIC_FILES}")
            t, q = value
            t = np.asarray(t, dtype=float).reshape(-1)
            q = np.asarray(q, dtype=float).reshape(-1)
            if t.shape != (3,) or q.shape != (4,) or not (np.all(np.isfinite(t)) and np.all(np.isfinite(q))):
                raise ValueError(f"extrinsic {name!r}: need finite translation (3,) and quaternion (4,), "
                                 f"got shapes {t.shape}, {q.shape}")
            norm = float(np.linalg.norm(q))
            if abs(norm - 1.0) > 1e-3:
                raise ValueError(f"extrinsic {name!r}: quaternion norm {norm:.6f}, expected a unit quaternion (qx, qy, qz, qw)")
            parent, child = name.split("_to_")
            doc = {"parent": parent, "child": child, "translation": t.tolist(), "rotation": (q / norm).tolist()}
            atomic_write_bytes(layout.extrinsic_path(self.root, name),
                               yaml.safe_dump(doc, default_flow_style=None, sort_keys=False).encode())
        if camera_intrinsic is not None:
            atomic_write_bytes(self.root / layout.CAMERA_INTRINSIC,
                               yaml.safe_dump(_plain(dict(camera_intrinsic)), default_flow_style=None,
                                              sort_keys=False).encode())
        if velodyne_xml is not None:
            atomic_write_bytes(self.root / layout.VELODYNE_INTRINSIC, velodyne_xml.encode())

    # -- runs --------------------------------------------------------------------------------
    def open_run(self, info: RunInfo, overwrite: bool = False) -> "RunWriter":
        """Context manager writing one run; an existing run directory is an error unless ``overwrite``."""
        return RunWriter(self.root, info.validate(), overwrite)

    def write_runs_csv(self, infos: Sequence[RunInfo]) -> None:
        atomic_write_bytes(self.root / layout.RUNS_CSV, runs_csv_bytes(infos))


def _as_int_ids(values, what: str) -> np.ndarray:
    arr = np.asarray(values)
    if arr.ndim != 1:
        raise ValueError(f"{what}: expected a 1-D array, got shape {arr.shape}")
    if arr.size and not np.issubdtype(arr.dtype, np.integer):
        if not np.all(np.isfinite(arr)) or not np.all(arr == np.round(arr)):
            raise ValueError(f"{what}: expected integer ids")
    return arr.astype(np.int64)


class _Stream:
    """Accumulates the rows of one timestamped table, enforcing shape, finiteness and order."""

    def __init__(self, name: str, columns: Sequence[str]):
        self.name, self.columns, self.chunks, self.last_t = name, tuple(columns), [], -np.inf
        self.time_col = self.columns.index("timestamp")

    def add(self, rows) -> None:
        arr = np.asarray(rows, dtype=np.float64)
        if arr.ndim != 2 or arr.shape[1] != len(self.columns):
            raise ValueError(f"{self.name}: array shape {arr.shape}, expected (N, {len(self.columns)}) columns {self.columns}")
        if not np.all(np.isfinite(arr)):
            bad = int(np.flatnonzero(~np.all(np.isfinite(arr), axis=1))[0])
            raise ValueError(f"{self.name}: row {bad} has NaN/inf values; expected finite numbers")
        _check_increasing(self.name, arr[:, self.time_col], self.last_t)
        if len(arr):
            self.last_t = float(arr[-1, self.time_col])
            self.chunks.append(arr)

    def array(self) -> np.ndarray:
        return np.concatenate(self.chunks) if self.chunks else np.empty((0, len(self.columns)))


def _check_increasing(what: str, t: np.ndarray, after: float) -> None:
    if t.size == 0:
        return
    if not np.all(np.isfinite(t)):
        raise ValueError(f"{what}: timestamps must be finite")
    if t[0] <= after or np.any(np.diff(t) <= 0):
        raise ValueError(f"{what}: timestamps must be strictly increasing (also across chunks)")


class RunWriter:
    """Writes one run into a hidden directory and publishes it on a clean ``__exit__``."""

    def __init__(self, root: Path, info: RunInfo, overwrite: bool):
        self.info = info
        self.final_dir = layout.run_path(root, info.run_id)
        recover_interrupted_runs(root)
        if self.final_dir.exists() and not overwrite:
            raise FileExistsError(f"{self.final_dir} already exists; pass overwrite=True to replace it")
        self.overwrite = overwrite
        self.dir = self.final_dir.parent / f".{info.dirname}.partial-{os.getpid()}-{uuid.uuid4().hex[:8]}"
        self.dir.mkdir(parents=True)
        self._seen_ids: set[int] = set()
        self._lgpr = _Stream("lgpr/frames.csv", layout.LGPR_FRAMES_COLUMNS + layout.LGPR_GPS_COLUMNS)
        self._has_lgpr_gps: bool | None = None
        self._tables = {"gps": _Stream("gps/gps.csv", layout.GPS_COLUMNS)}
        self._tables.update({k: _Stream(f"odom/{k}.csv", c) for k, c in _ODOM_FILES.items()})
        self._index = {"camera": _Stream("camera/camera.csv", layout.CAMERA_COLUMNS),
                       "lidar": _Stream("lidar/lidar.csv", layout.LIDAR_COLUMNS)}
        self._index_ids: dict[str, set[int]] = {"camera": set(), "lidar": set()}
        self._closed = False

    def __enter__(self) -> "RunWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:
            self.abort()
            return
        try:
            self.close()
        except BaseException:
            self.abort()
            raise

    def _sensor_dir(self, sensor: str) -> Path:
        if sensor not in self.info.sensors:
            raise ValueError(f"run {self.info.run_id}: sensor {sensor!r} is not in info.sensors {self.info.sensors}")
        d = self.dir / sensor
        d.mkdir(exist_ok=True)
        return d

    # -- LGPR --------------------------------------------------------------------------------
    def write_lgpr(self, frame_ids, timestamps, raw, gmr, lgpr_gps=None) -> None:
        """Append a chunk of LGPR frames: raw (.gpr) and mean-removed (.gmr), each (N, 11, 369) int8."""
        ids = _as_int_ids(frame_ids, "write_lgpr frame_ids")
        t = np.asarray(timestamps, dtype=np.float64).reshape(-1)
        n = ids.size
        raw, gmr = check_frames(raw), check_frames(gmr)
        if t.size != n or len(raw) != n or len(gmr) != n:
            raise ValueError(f"write_lgpr: {n} frame_ids, {t.size} timestamps, {len(raw)} raw, {len(gmr)} gmr frames")
        has_gps = lgpr_gps is not None
        if self._has_lgpr_gps is not None and has_gps != self._has_lgpr_gps:
            raise ValueError("write_lgpr: lgpr_gps must be given for every chunk or for none")
        self._has_lgpr_gps = has_gps
        gps = np.zeros((n, 3)) if not has_gps else np.asarray(lgpr_gps, dtype=np.float64)
        if gps.shape != (n, 3):
            raise ValueError(f"write_lgpr: lgpr_gps shape {gps.shape}, expected ({n}, 3) {layout.LGPR_GPS_COLUMNS}")
        new = set(ids.tolist())
        if len(new) != n or new & self._seen_ids:
            raise ValueError("write_lgpr: frame_ids must be unique within the run")
        self._lgpr.add(np.column_stack([ids, t, gps]))  # checks timestamps
        frames_dir = self._sensor_dir("lgpr") / "frames"
        frames_dir.mkdir(exist_ok=True)
        id_list, base = ids.tolist(), str(frames_dir)
        write_lgpr_frames([f"{base}/{i}.gpr" for i in id_list], raw)
        write_lgpr_frames([f"{base}/{i}.gmr" for i in id_list], gmr)
        self._seen_ids |= new

    # -- timestamped tables ------------------------------------------------------------------
    def write_gps(self, rows) -> None:
        self._sensor_dir("gps")
        self._tables["gps"].add(rows)

    def write_encoder(self, rows) -> None:
        self._sensor_dir("odom")
        self._tables["encoder"].add(rows)

    def write_imu(self, rows) -> None:
        self._sensor_dir("odom")
        self._tables["imu"].add(rows)

    def write_odom(self, rows) -> None:
        self._sensor_dir("odom")
        self._tables["odom"].add(rows)

    # -- optional sensors --------------------------------------------------------------------
    def _index_entry(self, sensor: str, frame_id, timestamp) -> Path:
        d = self._sensor_dir(sensor) / "frames"
        d.mkdir(exist_ok=True)
        fid = int(frame_id)
        if fid in self._index_ids[sensor]:
            raise ValueError(f"write_{sensor}: duplicate frame_id {fid}")
        self._index[sensor].add([[fid, float(timestamp)]])
        self._index_ids[sensor].add(fid)
        return d

    def write_camera(self, frame_id, timestamp, image) -> None:
        """Store an RGB (H, W, 3) or grey (H, W) uint8 image as frames/{frame_id}.png."""
        import cv2

        img = np.asarray(image)
        if img.dtype != np.uint8 or img.ndim not in (2, 3) or (img.ndim == 3 and img.shape[2] != 3):
            raise ValueError(f"write_camera: image {img.shape} {img.dtype}, expected (H, W, 3) or (H, W) uint8")
        d = self._index_entry("camera", frame_id, timestamp)
        bgr = img if img.ndim == 2 else cv2.cvtColor(img, cv2.COLOR_RGB2BGR)
        if not cv2.imwrite(str(d / f"{int(frame_id)}.png"), bgr):
            raise OSError(f"cv2.imwrite failed for {d / f'{int(frame_id)}.png'}")

    def write_lidar(self, frame_id, timestamp, points) -> None:
        """Store a (P, 4) x, y, z, intensity scan as binary PCD frames/{frame_id}.pcd."""
        from src.data.lidar.pcd import write_pcd

        pts = np.asarray(points)
        if pts.ndim != 2 or pts.shape[1] != 4:
            raise ValueError(f"write_lidar: points shape {pts.shape}, expected (P, 4) x, y, z, intensity")
        d = self._index_entry("lidar", frame_id, timestamp)
        pts = pts.astype(np.float32)
        # a plain write: the run directory is published by one rename (see the module docstring)
        write_pcd(d / f"{int(frame_id)}.pcd", dict(zip(("x", "y", "z", "intensity"), pts.T)), len(pts), 1,
                  atomic=False)

    # -- finalise ----------------------------------------------------------------------------
    def close(self) -> Path:
        """Write the index CSVs, check every listed sensor has data, publish the run directory."""
        if self._closed:
            return self.final_dir
        lgpr = self._lgpr.array()
        cols = layout.LGPR_FRAMES_COLUMNS + (layout.LGPR_GPS_COLUMNS if self._has_lgpr_gps else ())
        written = set()
        if len(lgpr):
            atomic_write_bytes(self.dir / "lgpr" / "frames.csv",
                               format_table(cols, lgpr[:, :len(cols)], integer_columns=("frame_id",)))
            written.add("lgpr")
        for name, stream in self._tables.items():
            arr = stream.array()
            if len(arr):
                sub = "gps" if name == "gps" else "odom"
                atomic_write_bytes(self.dir / sub / f"{name}.csv", format_table(stream.columns, arr))
                written.add(sub)
        for sensor, stream in self._index.items():
            arr = stream.array()
            if len(arr):
                atomic_write_bytes(self.dir / sensor / f"{sensor}.csv",
                                   format_table(stream.columns, arr, integer_columns=("frame_id",)))
                written.add(sensor)
        missing = [s for s in self.info.sensors if s not in written]
        if missing:
            raise GroundedFormatError(self.dir, f"run {self.info.run_id} lists sensors {missing} but no data was written for them",
                                      field="sensors", expected="data for every sensor in info.sensors")
        self._publish()
        self._closed = True
        return self.final_dir

    def _publish(self) -> None:
        old = None
        if self.final_dir.exists():
            if not self.overwrite:
                raise FileExistsError(f"{self.final_dir} appeared while writing; not replacing it")
            old = self.dir.with_name(self.dir.name.replace(".partial-", ".old-"))
            os.replace(self.final_dir, old)
        os.replace(self.dir, self.final_dir)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)

    def abort(self) -> None:
        shutil.rmtree(self.dir, ignore_errors=True)
        self._closed = True
