"""On-disk BEV segmentation dataset: the writer the BEV world uses and the validating reader (thesis 4.3.2).

One dataset is a folder of maps, each a stack of bird's-eye-view frames in the vehicle frame with
six channels {I, Z, R, G, B, SDT} and per-cell labels {background, road, intersection, lane_line}::

    <root>/manifest.json        written last, atomically (src.utils.atomic: tmp + fsync + os.replace)
    <root>/<map>/bev.npy        (n, 6, H, W) float16, NaN where no sensor data (SDT never NaN)
    <root>/<map>/labels.npy     (n, H, W) uint8 in {0..3}, 255 where the BEV has no data
    <root>/<map>/poses.csv      frame,timestamp,x,y,yaw (vehicle pose in the map's local frame)

Grid convention: vehicle at the grid centre, x forward, y left; row 0 is farthest forward,
column 0 farthest left. A folder without manifest.json is an incomplete dataset: the writer
removes an old manifest before it rewrites anything and writes the new one only in
``finalize``, so an interrupted run never looks complete; every array and pose file is itself
written atomically. The reader refuses arrays whose file size disagrees with their header (a
truncated copy), non-finite or non-positive resolutions, and non-finite poses.
"""

from __future__ import annotations

import csv
import io
import json
import math
import re
import tokenize
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from src.utils.atomic import atomic_open, atomic_write_text
from src.utils.errors import MapliteError

FORMAT = "maplite-bev"
VERSION = 1
CHANNELS = ("intensity", "height", "red", "green", "blue", "sdt")
CLASSES = ("background", "road", "intersection", "lane_line")
IGNORE_INDEX = 255
SPLITS = ("train", "val", "heldout")
POSE_FIELDS = ("frame", "timestamp", "x", "y", "yaw")
MANIFEST = "manifest.json"
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")
_MAX_METRES = 1e4   # ours: a BEV cell or SDT clip beyond 10 km is not a BEV grid
_MAX_COORD = 1e7    # ours: local-frame poses beyond 10,000 km are garbage
# what np.load raises on a damaged .npy (its header is a tokenized, evaluated dict literal)
_NPY_ERRORS = (ValueError, OSError, SyntaxError, TypeError, EOFError, KeyError, tokenize.TokenError, RecursionError,
               MemoryError)


class BevFormatError(MapliteError, ValueError):
    """A BEV dataset file that does not follow the format above; names the file, field and expected form."""


@dataclass
class _OpenMap:
    name: str
    source: str
    split: str
    bev_raw: Any
    label_raw: Any
    poses: list[tuple[int, float, float, float, float]] = field(default_factory=list)


class BevDatasetWriter:
    """Writes maps frame by frame, then the manifest.

    ``begin_map`` / ``append`` (one frame at a time) / ``end_map`` per map, or ``write_map`` with
    whole arrays; ``finalize`` writes manifest.json. Used as a context manager, it finalizes on a
    clean exit and leaves the dataset incomplete (no manifest) when the block raises.
    """

    def __init__(self, root: str | Path, shape: tuple[int, int], resolution_m: float = 0.2, sdt_clip_m: float = 20.0,
                 generator: dict | None = None, overwrite: bool = False):
        self.root = Path(root)
        self.shape = (int(shape[0]), int(shape[1]))
        if min(self.shape) <= 0:
            raise ValueError(f"BevDatasetWriter: shape {shape}, expected [H, W] positive")
        if not (math.isfinite(resolution_m) and math.isfinite(sdt_clip_m)) or resolution_m <= 0 or sdt_clip_m <= 0:
            raise ValueError(f"BevDatasetWriter: resolution_m={resolution_m}, sdt_clip_m={sdt_clip_m}; expected > 0")
        self.resolution_m, self.sdt_clip_m = float(resolution_m), float(sdt_clip_m)
        self.generator = dict(generator or {})
        manifest = self.root / MANIFEST
        if manifest.exists():
            if not overwrite:
                raise FileExistsError(f"{manifest}: a complete BEV dataset is already there (overwrite=True replaces it)")
            manifest.unlink()  # from here on the folder is an incomplete dataset until finalize
        self.root.mkdir(parents=True, exist_ok=True)
        self._open: dict[str, _OpenMap] = {}
        self._done: dict[str, dict] = {}
        self.finalized = False

    # ---- per map, frame by frame ----
    def begin_map(self, name: str, source: str, split: str) -> None:
        if not _NAME.match(name):
            raise ValueError(f"map name {name!r}: expected letters, digits, '_', '-', '.' (a folder name)")
        if split not in SPLITS:
            raise ValueError(f"map {name!r}: split {split!r}, expected one of {SPLITS}")
        if name in self._open or name in self._done:
            raise ValueError(f"map {name!r}: already written in this dataset")
        folder = self.root / name
        folder.mkdir(parents=True, exist_ok=True)
        self._open[name] = _OpenMap(name, str(source), split, open(folder / "bev.f16.partial", "wb"),
                                    open(folder / "labels.u8.partial", "wb"))

    def append(self, name: str, bev: np.ndarray, labels: np.ndarray, timestamp: float, x: float, y: float,
               yaw: float) -> int:
        """Add one frame to map ``name``; returns its frame index."""
        m = self._open.get(name)
        if m is None:
            raise ValueError(f"map {name!r}: not begun (call begin_map first)")
        h, w = self.shape
        bev = np.asarray(bev)
        labels = np.asarray(labels)
        if bev.shape != (len(CHANNELS), h, w):
            raise ValueError(f"map {name!r} frame {len(m.poses)}: bev shape {bev.shape}, expected {(len(CHANNELS), h, w)}")
        if labels.shape != (h, w):
            raise ValueError(f"map {name!r} frame {len(m.poses)}: labels shape {labels.shape}, expected {(h, w)}")
        if np.isnan(bev[CHANNELS.index("sdt")]).any():
            raise ValueError(f"map {name!r} frame {len(m.poses)}: sdt channel has NaN; it must be defined everywhere")
        bad = (labels >= len(CLASSES)) & (labels != IGNORE_INDEX)
        if bad.any() or (labels < 0).any():
            raise ValueError(f"map {name!r} frame {len(m.poses)}: labels outside {{0..{len(CLASSES) - 1}, {IGNORE_INDEX}}}")
        if not np.isfinite([timestamp, x, y, yaw]).all():
            raise ValueError(f"map {name!r} frame {len(m.poses)}: pose (t, x, y, yaw) = {(timestamp, x, y, yaw)}; "
                             "expected finite numbers")
        m.bev_raw.write(np.ascontiguousarray(bev, dtype="<f2").tobytes())
        m.label_raw.write(np.ascontiguousarray(labels, dtype=np.uint8).tobytes())
        m.poses.append((len(m.poses), float(timestamp), float(x), float(y), float(yaw)))
        return len(m.poses) - 1

    def end_map(self, name: str) -> None:
        """Turn the map's appended frames into bev.npy / labels.npy / poses.csv (each tmp + replace)."""
        m = self._open.pop(name, None)
        if m is None:
            raise ValueError(f"map {name!r}: not begun")
        m.bev_raw.close()
        m.label_raw.close()
        folder = self.root / name
        n, (h, w) = len(m.poses), self.shape
        _raw_to_npy(folder / "bev.f16.partial", folder / "bev.npy", np.dtype("<f2"), (n, len(CHANNELS), h, w))
        _raw_to_npy(folder / "labels.u8.partial", folder / "labels.npy", np.dtype(np.uint8), (n, h, w))
        with atomic_open(folder / "poses.csv", "w", newline="") as f:
            out = csv.writer(f)
            out.writerow(POSE_FIELDS)
            for frame, t, x, y, yaw in m.poses:
                out.writerow([frame, repr(t), repr(x), repr(y), repr(yaw)])
        self._done[name] = {"source": m.source, "frames": n, "split": m.split}

    def write_map(self, name: str, bev: np.ndarray, labels: np.ndarray, poses: Iterable, source: str,
                  split: str) -> None:
        """Whole map at once: bev (n,6,H,W), labels (n,H,W), poses rows of (timestamp, x, y, yaw)."""
        self.begin_map(name, source, split)
        poses = list(poses)
        if len(poses) != len(bev) or len(labels) != len(bev):
            raise ValueError(f"map {name!r}: {len(bev)} bev frames, {len(labels)} label frames, {len(poses)} poses")
        for b, lab, (t, x, y, yaw) in zip(bev, labels, poses):
            self.append(name, b, lab, t, x, y, yaw)
        self.end_map(name)

    def finalize(self) -> Path:
        """Write manifest.json (atomically): from now on the dataset is complete."""
        if self._open:
            raise ValueError(f"finalize: maps still open: {sorted(self._open)} (call end_map)")
        if not self._done:
            raise ValueError("finalize: no map written")
        manifest = {"format": FORMAT, "version": VERSION, "channels": list(CHANNELS), "classes": list(CLASSES),
                    "ignore_index": IGNORE_INDEX, "resolution_m": self.resolution_m, "shape": list(self.shape),
                    "sdt_clip_m": self.sdt_clip_m, "maps": self._done, "generator": self.generator}
        path = self.root / MANIFEST
        atomic_write_text(path, json.dumps(manifest, indent=2, allow_nan=False))
        self.finalized = True
        return path

    def abort(self) -> None:
        for m in self._open.values():
            m.bev_raw.close()
            m.label_raw.close()
        self._open.clear()

    def __enter__(self) -> "BevDatasetWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:
            self.abort()
        elif not self.finalized:
            self.finalize()


def _raw_to_npy(raw: Path, out: Path, dtype: np.dtype, shape: tuple[int, ...]) -> None:
    with atomic_open(out, "wb") as f:
        np.lib.format.write_array_header_1_0(f, {"descr": np.lib.format.dtype_to_descr(dtype), "fortran_order": False,
                                                 "shape": shape})
        with open(raw, "rb") as src:
            while chunk := src.read(1 << 24):
                f.write(chunk)
    raw.unlink()


# ---------------------------------------------------------------- reader
@dataclass(frozen=True)
class BevMap:
    name: str
    source: str
    split: str
    bev: np.ndarray          # (n, 6, H, W) float16 memmap
    labels: np.ndarray       # (n, H, W) uint8 memmap
    poses: dict[str, np.ndarray]  # frame, timestamp, x, y, yaw columns

    def __len__(self) -> int:
        return int(self.bev.shape[0])


@dataclass(frozen=True)
class BevDataset:
    root: Path
    manifest: dict
    maps: dict[str, BevMap]

    @property
    def channels(self) -> list[str]:
        return list(self.manifest["channels"])

    @property
    def classes(self) -> list[str]:
        return list(self.manifest["classes"])

    @property
    def shape(self) -> tuple[int, int]:
        return tuple(self.manifest["shape"])

    @property
    def resolution_m(self) -> float:
        return float(self.manifest["resolution_m"])

    @property
    def ignore_index(self) -> int:
        return int(self.manifest["ignore_index"])

    def split(self, split: str) -> list[BevMap]:
        if split not in SPLITS:
            raise ValueError(f"split {split!r}, expected one of {SPLITS}")
        return [m for m in self.maps.values() if m.split == split]


def _field(path: Path, manifest: dict, key: str, kind, what: str):
    if key not in manifest:
        raise BevFormatError(f"{path}: field '{key}' missing; expected {what}")
    value = manifest[key]
    if not isinstance(value, kind) or isinstance(value, bool):
        raise BevFormatError(f"{path}: field '{key}' is {value!r}; expected {what}")
    return value


def read_manifest(root: str | Path) -> dict:
    """Parse and check ``<root>/manifest.json`` (not the arrays)."""
    path = Path(root) / MANIFEST
    if path.is_dir():
        raise BevFormatError(f"{path}: is a directory; expected the maplite-bev manifest JSON file")
    if not path.is_file():
        raise BevFormatError(f"{path}: no manifest; the BEV dataset is missing or incomplete "
                             "(run `python simulate.py world=bev`)")
    try:
        manifest = json.loads(path.read_bytes().decode("utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise BevFormatError(f"{path}: not valid JSON in UTF-8 ({e}); expected the maplite-bev manifest") from None
    except OSError as e:
        raise BevFormatError(f"{path}: unreadable ({e.strerror or e}); expected the maplite-bev manifest") from None
    if not isinstance(manifest, dict):
        raise BevFormatError(f"{path}: top level is {type(manifest).__name__}; expected a JSON object")
    if manifest.get("format") != FORMAT:
        raise BevFormatError(f"{path}: field 'format' is {manifest.get('format')!r}; expected {FORMAT!r}")
    if manifest.get("version") != VERSION:
        raise BevFormatError(f"{path}: field 'version' is {manifest.get('version')!r}; expected {VERSION}")
    for key in ("channels", "classes"):
        v = _field(path, manifest, key, list, "a list of names")
        if not all(isinstance(s, str) for s in v):
            raise BevFormatError(f"{path}: field '{key}' is {v!r}; expected a list of names")
    _field(path, manifest, "ignore_index", int, "an integer label (255)")
    for key in ("resolution_m", "sdt_clip_m"):
        value = _field(path, manifest, key, (int, float), "a positive number (metres)")
        if not 0 < value <= _MAX_METRES:  # also false for NaN
            raise BevFormatError(f"{path}: field '{key}' is {manifest[key]!r}; expected a finite positive number "
                                 f"of metres, at most {_MAX_METRES:g}")
    shape = _field(path, manifest, "shape", list, "[H, W] positive integers")
    if len(shape) != 2 or not all(isinstance(s, int) and not isinstance(s, bool) and s > 0 for s in shape):
        raise BevFormatError(f"{path}: field 'shape' is {shape!r}; expected [H, W] positive integers")
    maps = _field(path, manifest, "maps", dict, "an object {map name: {source, frames, split}}")
    if not maps:
        raise BevFormatError(f"{path}: field 'maps' is empty; expected at least one map")
    for name, entry in maps.items():
        where = f"maps.{name}"
        if not _NAME.match(name):
            raise BevFormatError(f"{path}: field '{where}': map name is not a folder name")
        if not isinstance(entry, dict):
            raise BevFormatError(f"{path}: field '{where}' is {entry!r}; expected {{source, frames, split}}")
        if entry.get("split") not in SPLITS:
            raise BevFormatError(f"{path}: field '{where}.split' is {entry.get('split')!r}; expected one of {SPLITS}")
        frames = entry.get("frames")
        if not isinstance(frames, int) or isinstance(frames, bool) or frames < 0:
            raise BevFormatError(f"{path}: field '{where}.frames' is {frames!r}; expected a count >= 0")
        if not isinstance(entry.get("source"), str):
            raise BevFormatError(f"{path}: field '{where}.source' is {entry.get('source')!r}; expected a path string")
    return manifest


def _load_array(path: Path, dtype: np.dtype, shape: tuple[int, ...], mmap: bool) -> np.ndarray:
    if not path.is_file():
        raise BevFormatError(f"{path}: missing; expected a {dtype} array of shape {shape}")
    try:
        arr = np.load(path, mmap_mode="r" if mmap else None, allow_pickle=False)
    except _NPY_ERRORS as e:
        raise BevFormatError(f"{path}: not a readable .npy file ({type(e).__name__}: {e}); expected {dtype} {shape}") from None
    if arr.dtype != dtype:
        raise BevFormatError(f"{path}: dtype {arr.dtype}; expected {dtype}")
    if arr.shape != shape:
        raise BevFormatError(f"{path}: shape {arr.shape}; expected {shape} (from manifest.json)")
    if isinstance(arr, np.memmap):
        size, want = path.stat().st_size, arr.offset + arr.nbytes
        if size != want:
            raise BevFormatError(f"{path}: {size} bytes, {'truncated' if size < want else 'longer than its header says'}"
                                 f"; expected {want} bytes for {dtype} {shape}")
    return arr


def _read_poses(path: Path, n: int) -> dict[str, np.ndarray]:
    if not path.is_file():
        raise BevFormatError(f"{path}: {'is a directory' if path.is_dir() else 'missing'}; "
                             f"expected a CSV with header {','.join(POSE_FIELDS)}")
    try:
        rows = list(csv.reader(io.StringIO(path.read_bytes().decode("utf-8"), newline="")))
    except UnicodeDecodeError as e:
        raise BevFormatError(f"{path}: not UTF-8 text (byte {e.start}); expected a CSV with header "
                             f"{','.join(POSE_FIELDS)}") from None
    except (OSError, csv.Error) as e:
        raise BevFormatError(f"{path}: unreadable ({e}); expected a CSV with header {','.join(POSE_FIELDS)}") from None
    if not rows or tuple(rows[0]) != POSE_FIELDS:
        raise BevFormatError(f"{path}: header {rows[0] if rows else None}; expected {','.join(POSE_FIELDS)}")
    body = rows[1:]
    if len(body) != n:
        raise BevFormatError(f"{path}: {len(body)} pose rows; expected {n} (frames in manifest.json)")
    try:
        values = np.array([[float(v) for v in r] for r in body], dtype=np.float64).reshape(n, len(POSE_FIELDS))
    except ValueError as e:
        raise BevFormatError(f"{path}: a row is not {len(POSE_FIELDS)} numbers ({e})") from e
    if not np.array_equal(values[:, 0], np.arange(n)):
        raise BevFormatError(f"{path}: field 'frame' is not 0..{n - 1} in order")
    for i, key in enumerate(POSE_FIELDS[1:], 1):
        bad = ~np.isfinite(values[:, i]) | (np.abs(values[:, i]) > (_MAX_COORD if key in ("x", "y") else 1e12))
        if bad.any():
            row = int(np.flatnonzero(bad)[0])
            raise BevFormatError(f"{path}: line {row + 2} field '{key}' is {values[row, i]!r}; expected a finite "
                                 f"{'coordinate within ' + format(_MAX_COORD, 'g') + ' m' if key in ('x', 'y') else 'number'}")
    out = {k: values[:, i] for i, k in enumerate(POSE_FIELDS)}
    out["frame"] = out["frame"].astype(np.int64)
    return out


def _check_values(m: BevMap, folder: Path, n_classes: int, ignore: int, sdt: int | None, chunk: int = 16) -> None:
    for s in range(0, len(m), chunk):
        lab = np.asarray(m.labels[s:s + chunk])
        bad = (lab >= n_classes) & (lab != ignore)
        if bad.any():
            i = s + int(np.argwhere(bad)[0][0])
            raise BevFormatError(f"{folder / 'labels.npy'}: frame {i} has label {int(lab[bad][0])}; "
                                 f"expected 0..{n_classes - 1} or {ignore}")
        if sdt is not None and np.isnan(np.asarray(m.bev[s:s + chunk, sdt])).any():
            raise BevFormatError(f"{folder / 'bev.npy'}: channel 'sdt' has NaN in frames {s}..{s + chunk - 1}; "
                                 "expected a distance everywhere")


def read_bev_dataset(root: str | Path, check_values: bool = True, mmap: bool = True,
                     expect_channels: Iterable[str] | None = CHANNELS,
                     expect_classes: Iterable[str] | None = CLASSES) -> BevDataset:
    """Open a complete BEV dataset, memory-mapping its arrays.

    Raises ``BevFormatError`` (a ValueError) naming the file and field when the manifest is
    missing or malformed, the channel / class lists differ from ``expect_*`` (None: any), an
    array's shape or dtype disagrees with the manifest, or (``check_values``) a label is outside
    {0..C-1, ignore_index} or the SDT channel has NaN.
    """
    root = Path(root)
    manifest = read_manifest(root)
    for key, expect in (("channels", expect_channels), ("classes", expect_classes)):
        if expect is not None and list(manifest[key]) != list(expect):
            raise BevFormatError(f"{root / MANIFEST}: field '{key}' is {manifest[key]}; expected {list(expect)}")
    h, w = manifest["shape"]
    n_ch, n_cls = len(manifest["channels"]), len(manifest["classes"])
    maps = {}
    for name, entry in manifest["maps"].items():
        folder, n = root / name, entry["frames"]
        bev = _load_array(folder / "bev.npy", np.dtype("<f2"), (n, n_ch, h, w), mmap)
        labels = _load_array(folder / "labels.npy", np.dtype(np.uint8), (n, h, w), mmap)
        m = BevMap(name, entry["source"], entry["split"], bev, labels, _read_poses(folder / "poses.csv", n))
        if check_values:
            sdt = manifest["channels"].index("sdt") if "sdt" in manifest["channels"] else None
            _check_values(m, folder, n_cls, manifest["ignore_index"], sdt)
        maps[name] = m
    return BevDataset(root, manifest, maps)
