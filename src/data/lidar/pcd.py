"""PCD point clouds: the strict reader and the atomic writer of the lidar scans (thesis 3.3.2, 6.4).

A synthetic-world scan is an organised binary PCD, ``height`` = 64 rings, ``width`` = azimuth
columns, fields ``x y z intensity`` (float32), ``ring`` (uint16, 0 = top laser) and ``returned``
(uint8, 0 for a non-return, whose x, y, z, intensity are 0), the fields a Velodyne driver publishes
plus the non-return flag. Labels sit beside it in a SemanticKITTI ``.label`` file (see
``labels.py``). The GROUNDED runs store their scans as unorganised binary PCDs with fields
``x y z intensity`` (``read_pcd_points``).

The reader (``read_pcd``) parses the header itself and checks it against the PCD 0.7 form
(https://pointclouds.org/documentation/tutorials/pcd_file_format.html): FIELDS / SIZE / TYPE /
COUNT of one length, numeric sizes of a known type, POINTS = WIDTH x HEIGHT, a DATA line. The data
must hold exactly POINTS records: a binary body of POINTS x record size bytes, a compressed body
whose sizes agree with the header and the file, or POINTS ASCII lines. A file cut short by an
interrupted copy is therefore refused with a ``LidarFormatError`` naming the file and the field,
never read as a shorter scan. The writer goes through ``src.utils.atomic`` (ARCHITECTURE.md
"Errors and safety").
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

import numpy as np

from src.data.lidar.errors import LidarFormatError
from src.data.lidar.labels import read_label_file
from src.data.lidar.scan import Scan, check_points, road_labels
from src.utils.atomic import atomic_open

FIELDS = ("x", "y", "z", "intensity", "ring", "returned")
TYPES = (np.float32, np.float32, np.float32, np.float32, np.uint16, np.uint8)
ENCODINGS = ("ascii", "binary", "binary_compressed")

_PCD_TYPES = {("F", 4): "<f4", ("F", 8): "<f8", ("U", 1): "u1", ("U", 2): "<u2", ("U", 4): "<u4",
              ("U", 8): "<u8", ("I", 1): "i1", ("I", 2): "<i2", ("I", 4): "<i4", ("I", 8): "<i8"}
_KNOWN_KEYS = ("VERSION", "FIELDS", "SIZE", "TYPE", "COUNT", "WIDTH", "HEIGHT", "VIEWPOINT", "POINTS", "DATA")
_MAX_HEADER_BYTES = 1 << 16   # ours: a PCD header is ~11 short lines; anything longer is not a header
_MAX_FIELDS = 256             # ours: far above any sensor's fields, keeps a garbage header cheap to refuse


@dataclass(frozen=True)
class PcdHeader:
    """The checked header of a PCD file; ``dtype`` is the record (one point) as a numpy structured dtype."""
    fields: tuple[str, ...]
    sizes: tuple[int, ...]
    types: tuple[str, ...]
    counts: tuple[int, ...]
    width: int
    height: int
    points: int
    data: str
    data_offset: int

    @property
    def dtype(self) -> np.dtype:
        parts = []
        for i, (name, size, kind, count) in enumerate(zip(self.fields, self.sizes, self.types, self.counts)):
            name = f"_pad{i}" if name == "_" else name
            base = np.dtype(_PCD_TYPES[(kind, size)])
            parts.append((name, base) if count == 1 else (name, base, (count,)))
        return np.dtype(parts)


def _header_error(path: Path, field: str, problem: str, expected: str) -> LidarFormatError:
    return LidarFormatError(f"{path}: PCD header field '{field}' {problem}; expected {expected}")


def _ints(path: Path, key: str, values: list[str], minimum: int) -> tuple[int, ...]:
    out = []
    for v in values:
        try:
            n = int(v)
        except ValueError:
            raise _header_error(path, key, f"has the non-integer value {v!r}", f"integers >= {minimum}") from None
        if n < minimum:
            raise _header_error(path, key, f"is {n}", f"integers >= {minimum}")
        out.append(n)
    return tuple(out)


def _one_int(path: Path, key: str, header: dict, minimum: int, default: int | None = None) -> int:
    if key not in header:
        if default is not None:
            return default
        raise _header_error(path, key, "is missing", f"a '{key} <integer>' line before DATA")
    values = header[key]
    if len(values) != 1:
        raise _header_error(path, key, f"has {len(values)} values {values}", "one integer")
    return _ints(path, key, values, minimum)[0]


def parse_pcd_header(path: Path, blob: bytes) -> PcdHeader:
    """Parse and check the header at the start of ``blob`` (the bytes of ``path``)."""
    header: dict[str, list[str]] = {}
    pos = 0
    while True:
        end = blob.find(b"\n", pos)
        if end < 0 or end > _MAX_HEADER_BYTES:
            raise _header_error(path, "DATA", "line is missing (the header never ends)",
                                f"a 'DATA ascii|binary|binary_compressed' line within {_MAX_HEADER_BYTES} bytes")
        raw, pos = blob[pos:end], end + 1
        try:
            line = raw.decode("ascii").strip()
        except UnicodeDecodeError:
            raise LidarFormatError(f"{path}: PCD header line at byte {pos - len(raw) - 1} is not ASCII text; "
                                   "expected a PCD 0.7 header (VERSION, FIELDS, SIZE, TYPE, COUNT, WIDTH, HEIGHT, "
                                   "VIEWPOINT, POINTS, DATA)") from None
        if not line or line.startswith("#"):
            continue
        key, *values = line.split()
        key = key.upper()
        if key not in _KNOWN_KEYS:
            raise LidarFormatError(f"{path}: PCD header line {line[:60]!r} has the unknown field '{key}'; "
                                   f"expected one of {', '.join(_KNOWN_KEYS)}")
        if key in header:
            raise _header_error(path, key, "appears twice", "each header field once")
        header[key] = values
        if key == "DATA":
            break
    for key in ("FIELDS", "SIZE", "TYPE"):
        if key not in header:
            raise _header_error(path, key, "is missing", f"a '{key}' line before DATA")
    fields = tuple(header["FIELDS"])
    if not fields or len(fields) > _MAX_FIELDS:
        raise _header_error(path, "FIELDS", f"lists {len(fields)} fields", f"1 to {_MAX_FIELDS} field names")
    named = [f for f in fields if f != "_"]
    if len(set(named)) != len(named):
        raise _header_error(path, "FIELDS", f"repeats a name in {list(fields)}", "distinct field names")
    n = len(fields)
    sizes = _ints(path, "SIZE", header["SIZE"], 1)
    types = tuple(t.upper() for t in header["TYPE"])
    counts = _ints(path, "COUNT", header["COUNT"], 1) if "COUNT" in header else (1,) * n
    for key, values in (("SIZE", sizes), ("TYPE", types), ("COUNT", counts)):
        if len(values) != n:
            raise _header_error(path, key, f"has {len(values)} values for {n} FIELDS {list(fields)}",
                                "one value per field")
    for name, size, kind in zip(fields, sizes, types):
        if (kind, size) not in _PCD_TYPES:
            raise _header_error(path, "TYPE", f"of field '{name}' is {kind} with SIZE {size}",
                                "F (SIZE 4 or 8), U or I (SIZE 1, 2, 4 or 8)")
    width = _one_int(path, "WIDTH", header, 0)
    height = _one_int(path, "HEIGHT", header, 0, default=1)
    points = _one_int(path, "POINTS", header, 0, default=width * height)
    if points != width * height:
        raise _header_error(path, "POINTS", f"is {points} but WIDTH x HEIGHT = {width} x {height} = {width * height}",
                            "POINTS = WIDTH x HEIGHT")
    data = header["DATA"]
    if len(data) != 1 or data[0].lower() not in ENCODINGS:
        raise _header_error(path, "DATA", f"is {' '.join(data)!r}", " | ".join(ENCODINGS))
    return PcdHeader(fields, sizes, types, counts, width, height, points, data[0].lower(), pos)


def _decode_binary(path: Path, h: PcdHeader, body: bytes) -> np.ndarray:
    dtype = h.dtype
    want = h.points * dtype.itemsize
    if len(body) != want:
        raise LidarFormatError(f"{path}: binary PCD data is {len(body)} bytes but field 'POINTS' = {h.points} "
                               f"(WIDTH x HEIGHT = {h.width} x {h.height}) records of {dtype.itemsize} bytes need "
                               f"{want}; the file is {'truncated' if len(body) < want else 'longer than its header says'}")
    return np.frombuffer(body, dtype=dtype).copy()


def _decode_compressed(path: Path, h: PcdHeader, body: bytes) -> np.ndarray:
    import lzf

    dtype = h.dtype
    want = h.points * dtype.itemsize
    if h.points == 0 and len(body) in (0, 8):
        return np.zeros(0, dtype=dtype)
    if len(body) < 8:
        raise LidarFormatError(f"{path}: binary_compressed PCD data is {len(body)} bytes, shorter than its 8-byte "
                               f"size prefix; the file is truncated (field 'POINTS' = {h.points})")
    compressed, uncompressed = struct.unpack("<II", body[:8])
    if uncompressed != want:
        raise LidarFormatError(f"{path}: binary_compressed PCD says {uncompressed} uncompressed bytes but field "
                               f"'POINTS' = {h.points} records of {dtype.itemsize} bytes need {want}")
    if compressed != len(body) - 8:
        raise LidarFormatError(f"{path}: binary_compressed PCD says {compressed} compressed bytes but {len(body) - 8} "
                               f"follow; the file is {'truncated' if len(body) - 8 < compressed else 'longer than it says'} "
                               f"(field 'POINTS' = {h.points})")
    try:
        raw = lzf.decompress(body[8:], want) if want else b""
    except ValueError as err:
        raw, why = None, str(err)
    else:
        why = "corrupt LZF stream"
    if raw is None or len(raw) != want:
        raise LidarFormatError(f"{path}: binary_compressed PCD data does not decompress to {want} bytes ({why}); "
                               f"expected field 'POINTS' = {h.points} records")
    out = np.zeros(h.points, dtype=dtype)
    offset = 0
    for name in dtype.names:  # PCL stores the compressed body field by field (column-major)
        sub = dtype[name]
        nbytes = sub.itemsize * h.points
        out[name] = np.frombuffer(raw[offset:offset + nbytes], dtype=sub.base).reshape((h.points,) + sub.shape)
        offset += nbytes
    return out


def _decode_ascii(path: Path, h: PcdHeader, body: bytes) -> np.ndarray:
    try:
        text = body.decode("ascii")
    except UnicodeDecodeError as err:
        raise LidarFormatError(f"{path}: ASCII PCD data has a non-ASCII byte at offset {h.data_offset + err.start}; "
                               "expected numbers separated by spaces") from None
    lines = [ln for ln in text.splitlines() if ln.strip()]
    if len(lines) != h.points:
        raise LidarFormatError(f"{path}: ASCII PCD data has {len(lines)} point lines but field 'POINTS' = {h.points} "
                               f"(WIDTH x HEIGHT = {h.width} x {h.height}); the file is "
                               f"{'truncated' if len(lines) < h.points else 'longer than its header says'}")
    per_line = sum(h.counts)
    dtype = h.dtype
    if not lines:
        return np.zeros(0, dtype=dtype)
    tokens = [ln.split() for ln in lines]
    bad = next((i for i, t in enumerate(tokens) if len(t) != per_line), None)
    if bad is not None:
        raise LidarFormatError(f"{path}: ASCII PCD point {bad} has {len(tokens[bad])} values; expected {per_line} "
                               f"(FIELDS x COUNT of the header)")
    try:
        values = np.array(tokens, dtype=np.float64)
    except ValueError as err:
        raise LidarFormatError(f"{path}: ASCII PCD data has a non-numeric value ({err}); expected numbers") from None
    out = np.zeros(h.points, dtype=dtype)
    col = 0
    for name, kind, count in zip(dtype.names, h.types, h.counts):
        block = values[:, col:col + count]
        col += count
        if kind in ("U", "I"):
            info = np.iinfo(dtype[name].base)
            ok = np.isfinite(block) & (block == np.round(block)) & (block >= info.min) & (block <= info.max)
            if not ok.all():
                i = int(np.flatnonzero(~ok.all(axis=1))[0])
                raise LidarFormatError(f"{path}: ASCII PCD point {i} field '{name}' is not an integer in "
                                       f"[{info.min}, {info.max}] (TYPE {kind}); got {block[i].tolist()}")
        out[name] = block.reshape((h.points,) + dtype[name].shape).astype(dtype[name].base)
    return out


def read_pcd(path: str | Path) -> tuple[PcdHeader, np.ndarray]:
    """The checked header and the points (a structured array, one record per point) of a PCD file.

    ``LidarFormatError`` names the file and the header field for a missing or unreadable file, a
    malformed header, or data that does not hold exactly POINTS records (truncated or padded).
    """
    path = Path(path)
    if not path.is_file():
        raise LidarFormatError(f"{path}: PCD file not found" + (" (it is a directory)" if path.is_dir() else ""))
    try:
        blob = path.read_bytes()
    except OSError as err:
        raise LidarFormatError(f"{path}: PCD file unreadable ({err.strerror or err})") from None
    h = parse_pcd_header(path, blob)
    body = blob[h.data_offset:]
    decode = {"binary": _decode_binary, "binary_compressed": _decode_compressed, "ascii": _decode_ascii}[h.data]
    return h, decode(path, h, body)


def read_pcd_points(path: str | Path, fields=("x", "y", "z", "intensity")) -> np.ndarray:
    """(P, len(fields)) float32 of the named scalar fields (``x y z intensity`` for GROUNDED scans)."""
    path = Path(path)
    h, data = read_pcd(path)
    missing = [f for f in fields if f not in h.fields]
    if missing:
        raise LidarFormatError(f"{path}: PCD field(s) {missing} missing from FIELDS {list(h.fields)}; "
                               f"expected fields {' '.join(fields)}")
    multi = [f for f in fields if data.dtype[f].shape]
    if multi:
        raise LidarFormatError(f"{path}: PCD field(s) {multi} have COUNT > 1; expected scalar fields")
    return np.stack([data[f].astype(np.float32) for f in fields], axis=1).reshape(-1, len(fields))


def write_pcd(path: str | Path, columns: Mapping[str, np.ndarray], width: int, height: int = 1,
              encoding: str = "binary", atomic: bool = True) -> None:
    """Write ``columns`` (name -> (N,) array, N = width x height) as a PCD file.

    ``atomic=False`` is for files inside a directory that is itself published by a rename (a
    GROUNDED run being written): a per-file fsync there would only cost time.
    """
    path = Path(path)
    if encoding not in ("binary", "binary_compressed"):
        raise ValueError(f"write_pcd {path}: encoding {encoding!r}; expected 'binary' or 'binary_compressed'")
    arrays = [np.ascontiguousarray(a).reshape(-1) for a in columns.values()]
    n = int(width) * int(height)
    if any(len(a) != n for a in arrays):
        raise ValueError(f"write_pcd {path}: column lengths {[len(a) for a in arrays]}, expected width*height = {n}")
    inverse = {np.dtype(v): k for k, v in _PCD_TYPES.items()}
    descr = []
    for name, a in zip(columns, arrays):
        dt = a.dtype.newbyteorder("<") if a.dtype.byteorder == ">" else a.dtype
        if np.dtype(dt.str) not in inverse:
            raise ValueError(f"write_pcd {path}: column {name!r} has dtype {a.dtype}; expected a PCD type")
        descr.append((name, np.dtype(dt.str)))
    header = "\n".join([
        "# .PCD v0.7 - Point Cloud Data file format", "VERSION 0.7",
        "FIELDS " + " ".join(columns),
        "SIZE " + " ".join(str(inverse[d][1]) for _, d in descr),
        "TYPE " + " ".join(inverse[d][0] for _, d in descr),
        "COUNT " + " ".join("1" for _ in descr),
        f"WIDTH {int(width)}", f"HEIGHT {int(height)}", "VIEWPOINT 0 0 0 1 0 0 0", f"POINTS {n}",
    ])
    body = b""
    if encoding == "binary_compressed" and n:
        import lzf

        raw = b"".join(a.astype(d).tobytes() for a, (_, d) in zip(arrays, descr))
        packed = lzf.compress(raw)
        if packed is None:  # incompressible: plain binary is smaller
            encoding = "binary"
        else:
            body = struct.pack("<II", len(packed), len(raw)) + packed
    if encoding == "binary" and n:
        rec = np.zeros(n, dtype=np.dtype(descr))
        for a, (name, d) in zip(arrays, descr):
            rec[name] = a.astype(d)
        body = rec.tobytes()
    blob = (header + f"\nDATA {encoding}\n").encode("ascii") + body
    if atomic:
        with atomic_open(path, "wb") as fh:
            fh.write(blob)
    else:
        path.write_bytes(blob)


def write_scan_pcd(path: str | Path, xyz: np.ndarray, intensity: np.ndarray, ring: np.ndarray, returned: np.ndarray,
                   width: int, height: int) -> None:
    """Write an organised binary-compressed PCD atomically (``width * height`` points, ring-major)."""
    path = Path(path)
    xyz = np.asarray(xyz)
    if len(xyz) != width * height:
        raise ValueError(f"{path}: {len(xyz)} points, expected width*height = {width * height}")
    columns = {"x": xyz[:, 0], "y": xyz[:, 1], "z": xyz[:, 2], "intensity": intensity, "ring": ring, "returned": returned}
    write_pcd(path, {k: np.asarray(v).astype(t) for (k, v), t in zip(columns.items(), TYPES)}, width, height,
              encoding="binary_compressed")


def read_scan_pcd(path: str | Path, label_path: str | Path | None = None) -> Scan:
    """Read a scan PCD (and its .label file) into a Scan; LidarFormatError names the file on bad input."""
    path = Path(path)
    h, data = read_pcd(path)
    missing = [f for f in ("x", "y", "z", "intensity") if f not in h.fields]
    if missing:
        raise LidarFormatError(f"{path}: PCD has no field(s) {missing}; expected fields {list(FIELDS)}")
    multi = [f for f in FIELDS if f in h.fields and data.dtype[f].shape]
    if multi:
        raise LidarFormatError(f"{path}: PCD field(s) {multi} have COUNT > 1; expected scalar fields {list(FIELDS)}")
    xyz = np.stack([data["x"], data["y"], data["z"]], axis=1).astype(np.float32)
    returned = data["returned"].astype(bool) if "returned" in h.fields else np.ones(len(xyz), dtype=bool)
    check_points(path, xyz, returned)
    if "ring" in h.fields:
        ring = data["ring"]
        top = h.height - 1 if h.height > 1 else 1023  # ours: no lidar has 1024 lasers
        if (ring < 0).any() or (ring > top).any() or not np.isfinite(ring).all():
            raise LidarFormatError(f"{path}: PCD field 'ring' has values outside 0..{top} (HEIGHT {h.height}); "
                                   "expected laser indices")
        ring = ring.astype(np.int16)
    else:
        from src.data.lidar.range_image import recover_rings

        ring = recover_rings(xyz)
    intensity = data["intensity"].astype(np.float32)
    if not np.isfinite(intensity).all():
        raise LidarFormatError(f"{path}: PCD field 'intensity' has NaN or infinite values; expected finite intensities")
    label = (road_labels(read_label_file(label_path, len(xyz))) if label_path is not None
             else np.full(len(xyz), -1, dtype=np.int8))
    return Scan(xyz, intensity, ring, returned, label, source=str(path))
