"""Fault cases of the SemanticKITTI reader (src.data.lidar.semantickitti, thesis 3.4.2): bad scans and labels.

A ``.bin`` scan is float32 x, y, z, remission rows with no header, so the reader sees damage only
through the values: non-finite or far-away coordinates, remission outside KITTI's [0, 1], a
float64 file, a file whose points all sit at the sensor (text or zeros). The ``.label`` file must
hold one entry per point; that is also what catches a scan cut at a row boundary. Every
refusal is a LidarFormatError naming the file and what is wrong.

Fuzzed real scans: "whole" is the reference's structure (same number of points and labels),
finite coordinates within ``MAX_RANGE_M``, remission in [0, 1], rings in 0..63 and labels in
{-1, 0, 1}; a flipped mantissa bit legally moves a point, so values are not compared.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from src.data.lidar.scan import MAX_RANGE_M
from tests.faults.fuzz import fuzz_cases, same_finite_arrays
from tests.faults.harness import Case
from tests.helpers.paths import SEMANTICKITTI

C = "semantickitti"
REAL_BIN = SEMANTICKITTI / "000000.bin"
REAL_LABEL = SEMANTICKITTI / "000000.label"
F_REM = "SemanticKITTI with NaN or negative remission"
F_FAR = "SemanticKITTI with ... 1e30 coordinates"
F_F64 = "a float64 file read as garbage points"
F_BARE = "Bare exceptions instead of the project's own error classes"


def small_scan(n: int = 1024, seed: int = 0) -> np.ndarray:
    """(n, 4) float32 rows of a plausible scan: 8 rings, ranges 3..60 m, remission in [0, 0.99]."""
    rng = np.random.default_rng(seed)
    ring = np.repeat(np.arange(8), n // 8)
    az = np.tile(np.linspace(np.pi, -np.pi, n // 8, endpoint=False), 8)
    r = rng.uniform(3.0, 60.0, n)
    el = np.radians(2.0 - 3.0 * ring)
    pts = np.stack([r * np.cos(el) * np.cos(az), r * np.cos(el) * np.sin(az), r * np.sin(el) + 1.7,
                    rng.uniform(0.0, 0.99, n)], axis=1)
    return pts.astype(np.float32)


def _read_bin(path):
    from src.data.lidar.semantickitti import read_bin

    return read_bin(path)


def _read_scan(bin_path, label_path=None, **kw):
    from src.data.lidar.semantickitti import read_semantickitti

    return read_semantickitti(bin_path, label_path, **kw)


def _labels(tmp: Path, n: int, name: str = "s.label") -> Path:
    p = tmp / name
    np.full(n, 40, "<u4").tofile(p)
    return p


def with_points(edit, dtype="<f4"):
    """A case run: write small_scan() edited in place by ``edit(pts)``, as ``dtype``, and read it."""
    def run(tmp):
        pts = small_scan().astype(np.float64)
        edit(pts)
        p = tmp / "s.bin"
        pts.astype(dtype).tofile(p)
        return _read_bin(p)
    return run


def _set(i, j, value):
    def edit(pts):
        pts[i, j] = value
    return edit


def _bytes(data: bytes, name: str = "s.bin"):
    def run(tmp):
        p = tmp / name
        p.write_bytes(data)
        return _read_bin(p)
    return run


def _real_edit(edit):
    def run(tmp):
        pts = np.fromfile(REAL_BIN, "<f4").reshape(-1, 4).copy()
        edit(pts)
        p = tmp / "000000.bin"
        pts.tofile(p)
        return _read_scan(p, REAL_LABEL)
    return run


def _raw(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


def _label_case(make_label):
    def run(tmp):
        p = tmp / "s.bin"
        small_scan().tofile(p)
        return _read_scan(p, make_label(tmp))
    return run


def _real_float64(tmp):
    p = tmp / "000000.bin"
    np.fromfile(REAL_BIN, "<f4").astype("<f8").tofile(p)
    return _read_scan(p, REAL_LABEL)


def _real_cut_at_row(tmp):
    p = tmp / "000000.bin"
    data = REAL_BIN.read_bytes()
    p.write_bytes(data[: 16 * (len(data) // 32)])       # half the points, whole rows
    return _read_scan(p, REAL_LABEL)


def rings_in_range(scan) -> None:
    assert scan.ring.min() >= 0 and scan.ring.max() < 64, f"rings {scan.ring.min()}..{scan.ring.max()}"
    assert len(scan.ring) == len(scan.xyz) == len(scan.label)


def _degenerate_rings(tmp):
    p = tmp / "s.bin"
    np.tile(np.array([[5.0, 0.0, 0.0, 0.5]], np.float32), (200, 1)).tofile(p)   # one point, 200 times
    return _read_scan(p)


# ---- fuzzing of the real scan and label -------------------------------------------------------
def _copy(src: Path, name: str):
    def build(tmp):
        dst = tmp / name
        shutil.copyfile(src, dst)
        if name.endswith(".bin"):
            shutil.copyfile(REAL_LABEL, tmp / "000000.label")
        else:
            shutil.copyfile(REAL_BIN, tmp / "000000.bin")
        return dst
    return build


def _as_dict(scan) -> dict:
    return {"xyz": scan.xyz, "intensity": scan.intensity, "ring": scan.ring, "label": scan.label}


def read_real_pair(path: Path) -> dict:
    """The scan at ``path``'s stem (.bin + .label beside it), real points only, as arrays."""
    return _as_dict(_read_scan(path.with_suffix(".bin"), path.with_suffix(".label"), add_non_returns=False))


def whole_scan(result: dict, reference: dict) -> None:
    """Module doc: same structure, finite, in range."""
    same_finite_arrays(result, reference)
    assert np.abs(result["xyz"]).max() <= MAX_RANGE_M, "point beyond the range bound"
    assert ((result["intensity"] >= 0) & (result["intensity"] <= 1)).all(), "remission outside [0, 1]"
    assert result["ring"].min() >= 0 and result["ring"].max() < 64, "ring out of range"
    assert np.isin(result["label"], (-1, 0, 1)).all(), "label outside {-1, 0, 1}"


def cases() -> list[Case]:
    n = len(small_scan())
    out = [
        Case(C, "remission_nan", with_points(_set(5, 3, np.nan)), mentions=("s.bin", "remission"), finding=F_REM),
        Case(C, "remission_negative", with_points(_set(7, 3, -0.25)), mentions=("s.bin", "remission"), finding=F_REM),
        Case(C, "remission_inf", with_points(_set(9, 3, np.inf)), mentions=("s.bin", "remission"), finding=F_REM),
        Case(C, "remission_0_255_scale", with_points(lambda p: p.__setitem__((slice(None), 3), p[:, 3] * 255)),
             mentions=("s.bin", "remission", "[0, 1]"), finding=F_REM),
        Case(C, "coordinate_1e30", with_points(_set(3, 0, 1e30)), mentions=("s.bin", "beyond", "m of the sensor"),
             finding=F_FAR),
        Case(C, "coordinate_5km", with_points(_set(3, 1, -5000.0)), mentions=("s.bin", "beyond"), finding=F_FAR),
        Case(C, "coordinate_nan", with_points(_set(11, 2, np.nan)), mentions=("s.bin", "NaN"), finding=F_FAR),
        Case(C, "coordinate_inf", with_points(_set(11, 0, -np.inf)), mentions=("s.bin", "infinite"), finding=F_FAR),
        Case(C, "float64_file", with_points(lambda p: None, dtype="<f8"), mentions=("s.bin", "float64"), finding=F_F64),
        Case(C, "float64_real_scan", _real_float64, mentions=("000000.bin", "float64"), needs=(REAL_BIN, REAL_LABEL),
             finding=F_F64),
        Case(C, "float16_file", with_points(lambda p: None, dtype="<f2"), mentions=("s.bin",), finding=F_F64),
        Case(C, "all_points_at_sensor", with_points(lambda p: p.__setitem__(slice(None), 0.0)),
             mentions=("s.bin", "at the sensor"), finding=F_F64),
        Case(C, "text_file_as_scan", _bytes(("12.5 3.25 -1.5 0.25\n" * 64).encode()[:1280]),
             mentions=("s.bin",), finding=F_F64),
        Case(C, "size_not_whole_rows", _bytes(small_scan().tobytes()[:-6]), mentions=("s.bin", "multiple of 16"),
             finding="Truncated binaries are rejected"),
        Case(C, "empty_file", _bytes(b""), mentions=("s.bin", "empty scan"), finding=F_BARE),
        Case(C, "directory_in_place_of_bin", lambda tmp: _read_bin((tmp / "s.bin").mkdir() or tmp / "s.bin"),
             mentions=("s.bin", "directory"), finding=F_BARE),
        Case(C, "missing_bin", lambda tmp: _read_bin(tmp / "none.bin"), mentions=("none.bin", "not found"), finding=F_BARE),
        Case(C, "labels_fewer_than_points", _label_case(lambda tmp: _labels(tmp, n - 3)),
             mentions=("s.label", "labels for a scan of"), finding="labels count equal to points count"),
        Case(C, "labels_more_than_points", _label_case(lambda tmp: _labels(tmp, n + 8)),
             mentions=("s.label", "labels for a scan of"), finding="labels count equal to points count"),
        Case(C, "label_size_not_whole", _label_case(lambda tmp: _raw(tmp / "s.label", b"\0" * (4 * n + 2))),
             mentions=("s.label", "multiple of 4"), finding="Truncated binaries are rejected"),
        Case(C, "label_is_directory", _label_case(lambda tmp: (tmp / "s.label").mkdir() or tmp / "s.label"),
             mentions=("s.label",), finding=F_BARE),
        Case(C, "real_scan_one_nan_remission", _real_edit(lambda p: p.__setitem__((1000, 3), np.nan)),
             mentions=("000000.bin", "remission"), needs=(REAL_BIN, REAL_LABEL), finding=F_REM),
        Case(C, "real_scan_cut_at_row_boundary", _real_cut_at_row, mentions=("000000.label", "labels for a scan of"),
             needs=(REAL_BIN, REAL_LABEL), finding="Truncated binaries are rejected"),
        Case(C, "n_lasers_zero", lambda tmp: _read_scan(small_scan().tofile(tmp / "s.bin") or tmp / "s.bin", n_lasers=0),
             mentions=("n_lasers",), finding=F_BARE),
        Case(C, "degenerate_azimuths_rings_in_range", _degenerate_rings, expect="safe", check=rings_in_range,
             finding="range image of a degenerate scan"),
    ]
    out += fuzz_cases(C, "fuzz_real_bin", _copy(REAL_BIN, "000000.bin"), read_real_pair, whole_scan, seed=31,
                      needs=(REAL_BIN, REAL_LABEL))
    out += fuzz_cases(C, "fuzz_real_label", _copy(REAL_LABEL, "000000.label"), read_real_pair, whole_scan, seed=32,
                      n_flips=4, n_truncations=2, needs=(REAL_BIN, REAL_LABEL))
    return out
