"""Fault cases of the GROUNDED run readers (thesis 6.4.2): gps.csv, imu.csv, encoder.csv, odom.csv,
lgpr/frames.csv, the LGPR frame files (.gmr/.gpr), the lidar PCDs and camera PNGs.

Each case copies the small dataset of ``cases_grounded_runs.pristine_root`` (written by the real
writer), damages one file of run 1 and reads it through ``RunReader``. The physical bounds the
cases cross are those of ``src.data.grounded.layout.COLUMN_BOUNDS``. Also the fuzz targets of the
text readers (``FUZZ_TARGETS``, used by ``test_fuzz_grounded.py``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from src.data.grounded.reader import GroundedDataset
from tests.faults.cases_grounded_runs import dataset_copy, edit_field, insert_bytes, replace_with_directory, run1
from tests.faults.fuzz import fuzz_cases, same_finite_arrays
from tests.faults.harness import Case

FRAME = 1003  # a frame id of run 1 (ids 1000..1023)


def _reader(root: Path):
    return GroundedDataset(root).run(1)


def _damage(rel: str, damage, call):
    """A run: copy the dataset, ``damage(path)`` run 1's file ``rel``, then ``call(reader)``."""
    def run(tmp: Path):
        root = dataset_copy(tmp)
        damage(run1(root) / rel)
        return call(_reader(root))
    return run


def _set(column, value, line=5):
    return lambda p: edit_field(p, line, column, value)


def _table_cases(component, rel, call, fields, finding_1e300=""):
    """Cases shared by every timestamped table: ``fields`` is [(name, column, value, finding)]."""
    file = Path(rel).name
    out = [Case(component, name, _damage(rel, _set(col, val), call), mentions=(file, col), finding=finding)
           for name, col, val, finding in fields]
    out += [
        Case(component, "non_utf8_bytes", _damage(rel, lambda p: insert_bytes(p, 300), call),
             mentions=(file, "UTF-8")),
        Case(component, "non_utf8_header", _damage(rel, lambda p: insert_bytes(p, 3), call), mentions=(file, "UTF-8")),
        Case(component, "directory_in_place", _damage(rel, replace_with_directory, call), mentions=(file, "directory")),
        Case(component, "empty_file", _damage(rel, lambda p: p.write_bytes(b""), call), mentions=(file, "empty")),
        Case(component, "cut_mid_row", _damage(rel, lambda p: p.write_bytes(p.read_bytes()[:-7].rstrip(b"0123456789.-e")),
                                                call), mentions=(file,)),
        Case(component, "decreasing_timestamp", _damage(rel, _set("timestamp", "1600000000.0", 9), call),
             mentions=(file, "timestamp")),
        Case(component, "nanosecond_timestamps", _damage(rel, _set("timestamp", "1.6e18", 3), call),
             mentions=(file, "timestamp")),
        Case(component, "non_numeric_value", _damage(rel, _set(1, "n/a", 6), call), mentions=(file, "not a number")),
    ]
    return out


def _bad_quaternion(p: Path, line=7, values=("0.0", "0.0", "0.0", "0.0")):
    for col, v in zip(("qx", "qy", "qz", "qw"), values):
        edit_field(p, line, col, v)


def _gmr(reader):
    return reader.lgpr_frame(FRAME)


def _transposed(p: Path):
    frame = np.array([[int(v) for v in ln.split(",")] for ln in p.read_text().split()], dtype=np.int64)
    p.write_text("\n".join(",".join(map(str, row)) for row in frame.T) + "\n")


def _pcd(reader):
    return reader.lidar_points(20)


def cases() -> list[Case]:
    gps, imu, enc, odom = (lambda r: r.gps()), (lambda r: r.imu()), (lambda r: r.encoder()), (lambda r: r.odom())
    out: list[Case] = []
    out += _table_cases("grounded_gps", "gps/gps.csv", gps, [
        ("utm_x_1e300", "utm_x", "1e300", "1e300 in gps"),
        ("utm_y_1e300", "utm_y", "1e300", "1e300 in gps"),
        ("latitude_91", "latitude", "91.0", ""),
        ("longitude_nan", "longitude", "nan", ""),
        ("altitude_minus_1e6", "altitude", "-1e6", ""),
        ("vx_1e5", "vx", "1e5", ""),
        ("yaw_rate_inf", "yaw_rate", "inf", ""),
    ])
    out.append(Case("grounded_gps", "zero_quaternion", _damage("gps/gps.csv", _bad_quaternion, gps),
                    mentions=("gps.csv", "qx,qy,qz,qw")))
    out += _table_cases("grounded_imu", "odom/imu.csv", imu, [
        ("ax_1e300", "ax", "1e300", "1e300 in imu"),
        ("az_2000", "az", "2000.0", "1e300 in imu"),
        ("wz_1e4", "wz", "1e4", ""),
        ("wx_nan", "wx", "nan", ""),
    ])
    out += [
        Case("grounded_imu", "quaternion_norm_2", _damage("odom/imu.csv", lambda p: _bad_quaternion(p, 7, ("0", "0", "0", "2")),
                                                          imu), mentions=("imu.csv", "qw")),
        Case("grounded_imu", "zero_quaternion_means_no_orientation", _damage("odom/imu.csv", _bad_quaternion, imu),
             expect="safe", check=lambda t: len(t) == 401 and np.isfinite(t.array).all()),
    ]
    out += _table_cases("grounded_encoder", "odom/encoder.csv", enc, [
        ("left_distance_1e300", "left_distance", "1e300", ""),
        ("right_distance_nan", "right_distance", "nan", ""),
    ])
    out += _table_cases("grounded_odom", "odom/odom.csv", odom, [
        ("x_1e300", "x", "1e300", ""),
        ("z_inf", "z", "-inf", ""),
    ])
    out.append(Case("grounded_odom", "quaternion_norm_0_5", _damage(
        "odom/odom.csv", lambda p: _bad_quaternion(p, 7, ("0", "0", "0", "0.5")), odom), mentions=("odom.csv", "qx,qy,qz,qw")))

    idx = lambda r: r.lgpr_index()  # noqa: E731
    out += _table_cases("grounded_frames_csv", "lgpr/frames.csv", idx, [
        ("lgpr_utm_x_nan", "lgpr_utm_x", "nan", "NaN lgpr_utm_* prior columns"),
        ("lgpr_utm_y_nan", "lgpr_utm_y", "NaN", "NaN lgpr_utm_* prior columns"),
        ("lgpr_yaw_inf", "lgpr_yaw", "inf", "NaN lgpr_utm_* prior columns"),
        ("lgpr_utm_x_1e300", "lgpr_utm_x", "1e300", ""),
        ("frame_id_negative", "frame_id", "-3", ""),
        ("frame_id_fraction", "frame_id", "1003.5", ""),
    ])
    out += [
        # frame_id=1e20 used to reach the frame files as -9223372036854775808.gmr (int64 wrap-around).
        Case("grounded_frames_csv", "frame_id_1e20", _damage("lgpr/frames.csv", _set("frame_id", "1e20", 4),
                                                               lambda r: r.lgpr_frames()),
             mentions=("frames.csv", "frame_id", "1e+20"), finding="frame_id=1e20 names -9223372036854775808.gmr"),
        Case("grounded_frames_csv", "frame_id_2_pow_63", _damage("lgpr/frames.csv", _set("frame_id", "9223372036854775808", 4),
                                                                   lambda r: list(r.iter_lgpr_frames())),
             mentions=("frames.csv", "frame_id")),
        Case("grounded_frames_csv", "prior_columns_partial", _damage(
            "lgpr/frames.csv", lambda p: p.write_text(p.read_text().replace("lgpr_utm_y", "lgpr_northing", 1)), idx),
            mentions=("frames.csv", "lgpr_utm_y")),
        Case("grounded_frames_csv", "duplicate_frame_id", _damage("lgpr/frames.csv", _set("frame_id", "1000", 6), idx),
             mentions=("frames.csv", "frame_id")),
    ]

    gmr_rel = f"lgpr/frames/{FRAME}.gmr"
    comp = "grounded_lgpr_frame"
    out += [
        Case(comp, "directory_in_place", _damage(gmr_rel, replace_with_directory, _gmr), mentions=(".gmr", "directory"),
             finding="a directory in place of a .gmr raises IsADirectoryError"),
        Case(comp, "non_utf8_bytes", _damage(gmr_rel, lambda p: insert_bytes(p, 100), _gmr), mentions=(".gmr", "UTF-8"),
             finding="non-UTF8 bytes in a .gmr"),
        Case(comp, "truncated", _damage(gmr_rel, lambda p: p.write_bytes(p.read_bytes()[:-500]), _gmr),
             mentions=(".gmr", "truncated")),
        Case(comp, "value_300", _damage(gmr_rel, lambda p: edit_field(p, 4, 10, "300"), _gmr), mentions=(".gmr", "int8")),
        Case(comp, "empty_file", _damage(gmr_rel, lambda p: p.write_bytes(b""), _gmr), mentions=(".gmr", "empty")),
        Case(comp, "missing_file", _damage(gmr_rel, lambda p: p.unlink(), _gmr), mentions=(".gmr", "missing")),
        Case(comp, "extra_line", _damage(gmr_rel, lambda p: p.write_text(p.read_text() + "1," * 368 + "1\n"), _gmr),
             mentions=(".gmr", "values")),
        Case(comp, "frame_id_1e20_argument", _damage(gmr_rel, lambda p: None, lambda r: r.lgpr_frame(1e20)),
             mentions=("frame_id", "1e+20")),
        Case(comp, "frame_id_negative_argument", _damage(gmr_rel, lambda p: None, lambda r: r.lgpr_frame(-1)),
             mentions=("frame_id", "-1")),
        Case(comp, "frame_id_nan_argument", _damage(gmr_rel, lambda p: None, lambda r: r.lgpr_frame(float("nan"))),
             mentions=("frame_id", "nan")),
        Case(comp, "transposed_369x11_variant", _damage(gmr_rel, _transposed, _gmr), expect="safe",
             check=lambda f: f.shape == (11, 369) and f.dtype == np.int8),
    ]

    pcd_rel = "lidar/frames/20.pcd"
    comp = "grounded_lidar"
    out += [
        Case(comp, "truncated_binary", _damage(pcd_rel, lambda p: p.write_bytes(p.read_bytes()[:-16]), _pcd),
             mentions=("20.pcd", "POINTS"), finding="RunReader.lidar_points returned 49 of 50"),
        Case(comp, "truncated_mid_point", _damage(pcd_rel, lambda p: p.write_bytes(p.read_bytes()[:-170]), _pcd),
             mentions=("20.pcd",)),
        Case(comp, "garbage_header", _damage(pcd_rel, lambda p: p.write_bytes(b"\x89PNG\r\n" + p.read_bytes()[40:]), _pcd),
             mentions=("20.pcd",)),
        Case(comp, "directory_in_place", _damage(pcd_rel, replace_with_directory, _pcd), mentions=("20.pcd",)),
        Case(comp, "missing_file", _damage(pcd_rel, lambda p: p.unlink(), _pcd), mentions=("20.pcd", "missing")),
        Case(comp, "inf_point", _damage(pcd_rel, _inf_point, _pcd), mentions=("20.pcd", "x,y,z")),
        Case(comp, "empty_cloud_is_fine", _damage("lidar/frames/21.pcd", lambda p: None, lambda r: r.lidar_points(21)),
             expect="safe", check=lambda pts: pts.shape == (0, 4)),
        Case(comp, "frame_id_1e20_argument", _damage(pcd_rel, lambda p: None, lambda r: r.lidar_points(1e20)),
             mentions=("frame_id",)),
        Case(comp, "lidar_csv_frame_id_1e20", _damage("lidar/lidar.csv", _set("frame_id", "1e20", 2), lambda r: r.lidar_index()),
             mentions=("lidar.csv", "frame_id")),
    ]
    comp = "grounded_camera"
    out += [
        Case(comp, "garbage_png", _damage("camera/frames/10.png", lambda p: p.write_bytes(b"not a png"),
                                          lambda r: r.camera_image(10)), mentions=("10.png",)),
        Case(comp, "directory_in_place", _damage("camera/frames/10.png", replace_with_directory,
                                                 lambda r: r.camera_image(10)), mentions=("10.png",)),
        Case(comp, "camera_csv_timestamp_nan", _damage("camera/camera.csv", _set("timestamp", "nan", 2),
                                                       lambda r: r.camera_index()), mentions=("camera.csv", "timestamp")),
        Case(comp, "camera_csv_frame_id_negative", _damage("camera/camera.csv", _set("frame_id", "-10", 2),
                                                           lambda r: r.camera_index()), mentions=("camera.csv", "frame_id")),
        Case(comp, "frame_id_inf_argument", _damage("camera/camera.csv", lambda p: None,
                                                    lambda r: r.camera_image(float("inf"))), mentions=("frame_id",)),
    ]
    for name, (component, build, read, check) in FUZZ_TARGETS.items():
        out += fuzz_cases(component, f"fuzz_{name}", build, read, check, seed=2100 + len(name), n_flips=4, n_truncations=2)
    return out


def _inf_point(p: Path):
    raw = bytearray(p.read_bytes())
    start = raw.index(b"DATA binary\n") + len(b"DATA binary\n")
    raw[start:start + 4] = np.float32(np.inf).tobytes()
    p.write_bytes(bytes(raw))


# ---- fuzz targets: build(tmp) -> path, read(path) -> result, check(result, reference) ------------
def _build(rel: str):
    return lambda tmp: run1(dataset_copy(tmp)) / rel


def _reader_of(path: Path):
    """The RunReader of run 1 of the dataset holding ``path`` (runs/run_0001/<sensor>/...)."""
    root = next(p for p in path.parents if p.name == "runs").parent
    return _reader(root)


def _read_table(method):
    def read(path: Path):
        table = getattr(_reader_of(path), method)()
        # rows end at LF, as the reader reads them (a CR inside a row is whitespace around a number)
        lines = [ln for ln in path.read_bytes().split(b"\n") if ln.strip()]
        return table, len(lines) - 1
    return read


def _check_table(result, reference) -> None:
    """CSV has no row count: a file cut on a line boundary is a valid shorter file. The reader
    must return every data row the damaged file holds, with the reference's columns, all finite."""
    table, n_lines = result
    ref, _ = reference
    assert table.columns == ref.columns, f"columns {table.columns} != {ref.columns}"
    assert len(table) == n_lines, f"{len(table)} rows from {n_lines} data lines"
    assert np.isfinite(table.array).all(), "non-finite values"


def _read_frame(path: Path):
    return _reader_of(path).lgpr_frame(int(path.stem), path.suffix[1:])


def _check_frame(result, reference) -> None:
    same_finite_arrays(result, reference)
    assert result.dtype == np.int8


FUZZ_TARGETS = {
    "gps_csv": ("grounded_gps", _build("gps/gps.csv"), _read_table("gps"), _check_table),
    "imu_csv": ("grounded_imu", _build("odom/imu.csv"), _read_table("imu"), _check_table),
    "encoder_csv": ("grounded_encoder", _build("odom/encoder.csv"), _read_table("encoder"), _check_table),
    "odom_csv": ("grounded_odom", _build("odom/odom.csv"), _read_table("odom"), _check_table),
    "frames_csv": ("grounded_frames_csv", _build("lgpr/frames.csv"), _read_table("lgpr_index"), _check_table),
    "gmr_frame": ("grounded_lgpr_frame", _build(f"lgpr/frames/{FRAME}.gmr"), _read_frame, _check_frame),
}
