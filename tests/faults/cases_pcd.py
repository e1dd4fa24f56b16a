"""Fault cases of the PCD reader (src/data/lidar/pcd.py) and the .label files beside it (thesis 3.3.2):
truncated and padded binary bodies, ASCII files shorter than their header, malformed headers,
and seeded byte flips / truncations of written scans."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from src.data.lidar.labels import read_label_file, write_label_file
from src.data.lidar.pcd import read_pcd, read_pcd_points, read_scan_pcd, write_pcd, write_scan_pcd
from tests.faults import fuzz
from tests.faults.harness import Case

C = "pcd"
HEADER = ("VERSION 0.7\nFIELDS x y z intensity\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\n"
          "WIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA {data}\n")


def _points(n: int, seed: int = 0) -> np.ndarray:
    # whole numbers: compressible, so binary_compressed files really are compressed
    return np.random.default_rng(seed).integers(-50, 50, (n, 4)).astype(np.float32)


def _binary(tmp: Path, n: int = 1000, encoding: str = "binary", name: str = "a.pcd") -> Path:
    pts = _points(n)
    path = tmp / name
    write_pcd(path, dict(zip(("x", "y", "z", "intensity"), pts.T)), n, 1, encoding=encoding)
    return path


def _scan(tmp: Path, encoding: str = "binary_compressed") -> Path:
    width, height = 32, 8
    n = width * height
    rng = np.random.default_rng(1)
    xyz = rng.integers(-30, 30, (n, 3)).astype(np.float32)
    ring = np.repeat(np.arange(height), width).astype(np.uint16)
    path = tmp / "scan.pcd"
    if encoding == "binary_compressed":
        write_scan_pcd(path, xyz, rng.integers(0, 100, n).astype(np.float32), ring, np.ones(n, np.uint8), width, height)
        assert b"binary_compressed" in path.read_bytes()[:300]
    else:
        cols = {"x": xyz[:, 0], "y": xyz[:, 1], "z": xyz[:, 2], "intensity": rng.random(n).astype(np.float32),
                "ring": ring, "returned": np.ones(n, np.uint8)}
        write_pcd(path, cols, width, height, encoding=encoding)
    return path


def _text(tmp: Path, text: str | bytes, name: str = "a.pcd") -> Path:
    path = tmp / name
    path.write_bytes(text.encode() if isinstance(text, str) else text)
    return path


def _ascii(n_header: int, rows: list[str]) -> str:
    return HEADER.format(n=n_header, data="ascii") + "".join(r + "\n" for r in rows)


def _cut(path: Path, keep_bytes: int) -> Path:
    path.write_bytes(path.read_bytes()[:keep_bytes])
    return path


def _truncated_binary(tmp):
    path = _binary(tmp)  # 1000 points of 16 bytes
    size = path.stat().st_size
    return read_pcd_points(_cut(path, size - 100 * 16))  # 900 of 1000 points left


def _padded_binary(tmp):
    path = _binary(tmp)
    path.write_bytes(path.read_bytes() + b"\0" * 16)
    return read_pcd_points(path)


def _half_record(tmp):
    path = _binary(tmp)
    return read_pcd_points(_cut(path, path.stat().st_size - 7))


def _compressed_truncated(tmp):
    path = _binary(tmp, encoding="binary_compressed")
    return read_pcd_points(_cut(path, path.stat().st_size - 40))


def _compressed_size_lies(tmp):
    path = _binary(tmp, encoding="binary_compressed")
    blob = bytearray(path.read_bytes())
    at = blob.index(b"DATA binary_compressed\n") + len(b"DATA binary_compressed\n")
    blob[at + 4:at + 8] = (900 * 16).to_bytes(4, "little")  # uncompressed size of 900 points
    path.write_bytes(bytes(blob))
    return read_pcd_points(path)


def _compressed_only_prefix(tmp):
    path = _binary(tmp, encoding="binary_compressed")
    blob = path.read_bytes()
    at = blob.index(b"DATA binary_compressed\n") + len(b"DATA binary_compressed\n")
    return read_pcd_points(_cut(path, at + 5))


def _lidar_points_truncated(tmp):
    """RunReader.lidar_points over a binary PCD that lost its last point (49 of 50)."""
    from src.data.grounded import layout
    from src.data.grounded.reader import RunReader
    from src.data.grounded.layout import RunInfo

    info = RunInfo(run_id=1, date="2021-02-03", road_type="rural", route_id=7, weather="clear", direction=1,
                   lane="right", length=0.04, duration=4.0, sensors=("lgpr", "gps", "lidar"))
    run = layout.run_path(tmp, 1)
    for sensor in ("lgpr", "gps", "lidar/frames"):
        (run / sensor).mkdir(parents=True)
    path = _binary(run / "lidar" / "frames", n=50, name="0.pcd")
    _cut(path, path.stat().st_size - 16)
    return RunReader(tmp, info).lidar_points(0)


def _header_case(name, header, mentions, finding="check header fields"):
    body = b"\0" * 16
    return Case(C, name, lambda tmp: read_pcd(_text(tmp, header.encode() + body)), mentions=("a.pcd",) + mentions,
                finding=finding)


def _label_truncated(tmp):
    write_label_file(tmp / "a.label", np.full(100, 40, np.uint32))
    _cut(tmp / "a.label", 398)
    return read_label_file(tmp / "a.label", 100)


def _label_short(tmp):
    write_label_file(tmp / "a.label", np.full(96, 40, np.uint32))
    return read_label_file(tmp / "a.label", 100)


def _scan_nan(tmp):
    path = _scan(tmp, encoding="binary")
    h, data = read_pcd(path)
    blob = bytearray(path.read_bytes())
    nan = np.array([np.nan], "<f4").tobytes()
    blob[h.data_offset:h.data_offset + 4] = nan  # x of point 0
    path.write_bytes(bytes(blob))
    return read_scan_pcd(path)


def _scan_bad_ring(tmp):
    width, height = 4, 2
    cols = {"x": np.ones(8, np.float32), "y": np.ones(8, np.float32), "z": np.ones(8, np.float32),
            "intensity": np.ones(8, np.float32), "ring": np.array([0, 1, 2, 3, 0, 1, 7, 9], np.uint16),
            "returned": np.ones(8, np.uint8)}
    write_pcd(tmp / "scan.pcd", cols, width, height)
    return read_scan_pcd(tmp / "scan.pcd")


def _scan_reference(tmp):
    """A good scan reads whole (the reference the fuzz cases are measured against)."""
    return read_scan_pcd(_scan(tmp))


def _scan_result(scan):
    return {"xyz": scan.xyz, "intensity": scan.intensity, "ring": scan.ring.astype(float), "returned": scan.returned}


def _fuzz_read_scan(path):
    return _scan_result(read_scan_pcd(path))


def _good_scan_check(result):
    assert result.xyz.shape == (256, 3) and np.isfinite(result.xyz).all()


def cases() -> list[Case]:
    trunc = "Truncated PCD files are accepted with fewer points"
    out = [
        Case(C, "binary_truncated_900_of_1000", _truncated_binary, mentions=("a.pcd", "POINTS", "truncated"),
             finding=trunc + " (binary: 900 of 1000 points)"),
        Case(C, "binary_padded", _padded_binary, mentions=("a.pcd", "POINTS"), finding=trunc),
        Case(C, "binary_half_record", _half_record, mentions=("a.pcd", "POINTS"), finding=trunc),
        Case(C, "compressed_truncated", _compressed_truncated, mentions=("a.pcd", "POINTS"), finding=trunc),
        Case(C, "compressed_uncompressed_size_lies", _compressed_size_lies, mentions=("a.pcd", "POINTS"),
             finding=trunc),
        Case(C, "compressed_only_prefix", _compressed_only_prefix, mentions=("a.pcd", "POINTS"), finding=trunc),
        Case(C, "ascii_header_promises_more", lambda tmp: read_pcd(_text(tmp, _ascii(5, ["1 2 3 4"] * 3))),
             mentions=("a.pcd", "POINTS"), finding="ASCII: a header that promises more points than the file holds"),
        Case(C, "ascii_more_lines_than_header", lambda tmp: read_pcd(_text(tmp, _ascii(2, ["1 2 3 4"] * 3))),
             mentions=("a.pcd", "POINTS")),
        Case(C, "ascii_short_line", lambda tmp: read_pcd(_text(tmp, _ascii(2, ["1 2 3 4", "1 2 3"]))),
             mentions=("a.pcd", "point 1")),
        Case(C, "ascii_non_numeric", lambda tmp: read_pcd(_text(tmp, _ascii(2, ["1 2 3 4", "1 2 x 4"]))),
             mentions=("a.pcd", "non-numeric")),
        Case(C, "ascii_non_ascii_byte", lambda tmp: read_pcd(_text(tmp, _ascii(1, ["1 2 3 4"]).encode() + b"\xff\n")),
             mentions=("a.pcd", "non-ASCII")),
        Case(C, "lidar_points_49_of_50", _lidar_points_truncated, mentions=("0.pcd", "POINTS"),
             finding="RunReader.lidar_points returned 49 of 50"),
        _header_case("fields_size_mismatch", HEADER.format(n=1, data="binary").replace("SIZE 4 4 4 4", "SIZE 4 4 4"),
                     ("SIZE",)),
        _header_case("type_unknown", HEADER.format(n=1, data="binary").replace("TYPE F F F F", "TYPE F F F X"),
                     ("TYPE",)),
        _header_case("size_non_numeric", HEADER.format(n=1, data="binary").replace("SIZE 4 4 4 4", "SIZE 4 4 four 4"),
                     ("SIZE", "non-integer")),
        _header_case("count_zero", HEADER.format(n=1, data="binary").replace("COUNT 1 1 1 1", "COUNT 1 0 1 1"),
                     ("COUNT",)),
        _header_case("count_mismatch", HEADER.format(n=1, data="binary").replace("COUNT 1 1 1 1", "COUNT 1 1"),
                     ("COUNT",)),
        _header_case("missing_data_line", HEADER.format(n=1, data="binary").replace("DATA binary\n", ""), ("DATA",)),
        _header_case("data_encoding_unknown", HEADER.format(n=1, data="zip"), ("DATA",)),
        _header_case("points_not_width_x_height", HEADER.format(n=1, data="binary").replace("POINTS 1", "POINTS 7"),
                     ("POINTS", "WIDTH")),
        _header_case("width_negative", HEADER.format(n=1, data="binary").replace("WIDTH 1", "WIDTH -1"), ("WIDTH",)),
        _header_case("points_non_numeric", HEADER.format(n=1, data="binary").replace("POINTS 1", "POINTS many"),
                     ("POINTS",)),
        _header_case("fields_missing", HEADER.format(n=1, data="binary").replace("FIELDS x y z intensity\n", ""),
                     ("FIELDS",)),
        _header_case("field_twice", HEADER.format(n=1, data="binary").replace("FIELDS x y z intensity",
                                                                              "FIELDS x y x intensity"), ("FIELDS",)),
        _header_case("unknown_header_key", "GARBAGE 1 2\n" + HEADER.format(n=1, data="binary"), ("GARBAGE",)),
        Case(C, "header_not_ascii", lambda tmp: read_pcd(_text(tmp, b"VERSION 0.7\nFIELDS x\xff\xfe y\n")),
             mentions=("a.pcd", "ASCII")),
        Case(C, "empty_file", lambda tmp: read_pcd(_text(tmp, b"")), mentions=("a.pcd", "DATA")),
        Case(C, "directory_in_place", lambda tmp: read_pcd((tmp / "a.pcd").mkdir() or tmp / "a.pcd"),
             mentions=("a.pcd", "directory")),
        Case(C, "missing_file", lambda tmp: read_pcd(tmp / "a.pcd"), mentions=("a.pcd", "not found")),
        Case(C, "no_xyz_field", lambda tmp: read_pcd_points(_text(tmp, HEADER.format(n=1, data="binary").replace(
             "FIELDS x y z intensity", "FIELDS a b c d").encode() + b"\0" * 16)), mentions=("a.pcd", "x")),
        Case(C, "scan_nan_x", _scan_nan, mentions=("scan.pcd", "NaN")),
        Case(C, "scan_ring_beyond_height", _scan_bad_ring, mentions=("scan.pcd", "ring")),
        Case(C, "label_truncated", _label_truncated, mentions=("a.label",), finding=trunc),
        Case(C, "label_count_short", _label_short, mentions=("a.label", "96")),
        Case(C, "good_scan_reads_whole", _scan_reference, expect="safe", check=_good_scan_check),
    ]
    out += fuzz.fuzz_cases(C, "fuzz_scan_compressed", lambda tmp: _scan(tmp), _fuzz_read_scan,
                           fuzz.same_finite_arrays, seed=21)
    out += fuzz.fuzz_cases(C, "fuzz_scan_binary", lambda tmp: _scan(tmp, encoding="binary"), _fuzz_read_scan,
                           fuzz.same_finite_arrays, seed=22)
    return out


def _ascii_scan(tmp: Path) -> Path:
    """A small organised ASCII scan (x y z intensity ring returned), 8 x 4 points."""
    rng = np.random.default_rng(3)
    rows = [f"{x:.3f} {y:.3f} {z:.3f} {i:.2f} {r} 1" for (x, y, z, i), r in
            zip(rng.uniform(-20, 20, (32, 4)), np.repeat(np.arange(4), 8))]
    header = ("VERSION 0.7\nFIELDS x y z intensity ring returned\nSIZE 4 4 4 4 2 1\nTYPE F F F F U U\n"
              "COUNT 1 1 1 1 1 1\nWIDTH 8\nHEIGHT 4\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 32\nDATA ascii\n")
    return _text(tmp, header + "\n".join(rows) + "\n", name="scan.pcd")


# (component, build(tmp) -> path, read(path), check(result, reference)) for test_fuzz_binary.py
FUZZ_TARGETS = {
    "pcd_scan_compressed": (C, _scan, _fuzz_read_scan, fuzz.same_finite_arrays),
    "pcd_scan_binary": (C, lambda tmp: _scan(tmp, encoding="binary"), _fuzz_read_scan, fuzz.same_finite_arrays),
    "pcd_scan_ascii": (C, _ascii_scan, _fuzz_read_scan, fuzz.same_finite_arrays),
}
