"""Pack a GROUNDED run into memory-mappable arrays (thesis 6.4.2, 5.6.3).

Reading ~100k small CSV frame files per run is too slow for training, so a run is converted once
into ``{kind}.npy`` (N, 11, 369) int8 per frame kind plus ``poses.npy`` (ground truth per frame,
columns listed in the manifest), in an ``out_dir`` the caller chooses (the dataset root may be
read-only).

Resumable: frames are parsed in chunks; after each chunk the memory map is flushed and
``progress.json`` (atomically replaced) records the chunk's CRC32. An interrupted pack resumes at
the first chunk whose recorded CRC does not verify.
Atomic: arrays are filled under ``*.part`` names; ``manifest.json`` is written last via
``os.replace``. ``open_packed`` refuses a directory without a valid manifest, and ``pack_run``
deletes a manifest whose source fingerprint (run, frames.csv, gps.csv, kinds, chunking) no longer
matches before redoing the pack, so nothing half-done ever looks complete.
"""

from __future__ import annotations

import hashlib
import json
import os
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from src.data.grounded import layout
from src.data.grounded.csvio import Table, atomic_write_bytes, read_lgpr_frame
from src.data.grounded.errors import GroundedFormatError
from src.data.grounded.layout import RunInfo
from src.data.grounded.reader import GroundedDataset, RunReader, frame_kind

PACK_VERSION = 1
MANIFEST = "manifest.json"
PROGRESS = "progress.json"
POSES_FILE = "poses.npy"


@dataclass
class PackedRun:
    """A completed pack: ``frames(kind)`` is a read-only memory map, ``poses`` a Table."""

    out_dir: Path
    info: RunInfo
    kinds: tuple[str, ...]
    poses: Table = field(repr=False)
    manifest: dict = field(repr=False)

    def frames(self, kind: str = "gmr") -> np.ndarray:
        kind = frame_kind(kind)
        if kind not in self.kinds:
            raise KeyError(f"kind {kind!r} was not packed in {self.out_dir}; packed kinds {self.kinds}")
        return np.load(self.out_dir / f"{kind}.npy", mmap_mode="r")

    @property
    def frame_ids(self) -> np.ndarray:
        return self.poses["frame_id"].astype(np.int64)

    def __len__(self) -> int:
        return len(self.poses)


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _crc(arr: np.ndarray) -> int:
    return zlib.crc32(memoryview(np.ascontiguousarray(arr)).cast("B"))


def _info_from_row(row: dict) -> RunInfo:
    row = dict(row)
    row["sensors"] = tuple(s for s in row["sensors"].split(",") if s)
    return RunInfo(**row)


def _fingerprint(run: RunReader, n_frames: int, kinds, chunk_frames: int, outside: str) -> dict:
    return {
        "version": PACK_VERSION,
        "run_dir": str(run.dir.resolve()),
        "info": run.info.as_row(),
        "frames_csv_sha256": _sha256(run.dir / "lgpr" / "frames.csv"),
        "gps_csv_sha256": _sha256(run.dir / "gps" / "gps.csv"),
        "n_frames": int(n_frames),
        "kinds": list(kinds),
        "chunk_frames": int(chunk_frames),
        "outside": outside,
    }


def _read_json(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (FileNotFoundError, ValueError):
        return None


def _write_json(path: Path, doc: dict) -> None:
    atomic_write_bytes(path, json.dumps(doc, indent=1, sort_keys=True).encode())


def _parse_chunk(paths: Sequence[str], out: np.ndarray) -> None:
    """Parse frame files into ``out`` (len(paths), 11, 369); the packer's hot loop."""
    for i, p in enumerate(paths):
        out[i] = read_lgpr_frame(p)


def _pose_table(run: RunReader, outside: str) -> Table:
    gt = run.ground_truth(outside)
    index = run.lgpr_index()
    extra = [c for c in layout.LGPR_GPS_COLUMNS if c in index]
    if not extra:
        return gt
    return Table(gt.columns + tuple(extra), np.column_stack([gt.array] + [index[c] for c in extra]), gt.source, gt.line0)


def pack_run(dataset_or_root, run_id: int, out_dir: Path | str, kinds: Sequence[str] = ("gmr",),
             chunk_frames: int = 4096, outside: str = "error") -> PackedRun:
    """Pack ``run_id`` into ``out_dir`` (resuming a matching interrupted pack); return the PackedRun.

    ``outside`` is passed to the ground truth (frames outside the GPS span: 'error' or 'flag').
    """
    ds = dataset_or_root if isinstance(dataset_or_root, GroundedDataset) else GroundedDataset(dataset_or_root)
    kinds = tuple(dict.fromkeys(frame_kind(k) for k in kinds))
    if chunk_frames < 1:
        raise ValueError(f"chunk_frames must be >= 1, got {chunk_frames}")
    run = ds.run(run_id)
    index = run.lgpr_index()
    n = len(index)
    source = _fingerprint(run, n, kinds, chunk_frames, outside)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)

    manifest_path = out_dir / MANIFEST
    manifest = _read_json(manifest_path)
    if manifest is not None:
        if manifest.get("source") == source:
            try:
                return open_packed(out_dir)
            except GroundedFormatError:
                pass
        manifest_path.unlink()  # stale or broken: nothing may look complete while we redo it

    poses = _pose_table(run, outside)  # fails early (e.g. frames outside GPS span) before heavy work

    progress_path = out_dir / PROGRESS
    progress = _read_json(progress_path)
    if progress is None or progress.get("source") != source:
        progress = {"source": source, "chunks": {k: [] for k in kinds}, "complete": []}
        for k in kinds:
            for name in (f"{k}.npy.part", f"{k}.npy"):
                (out_dir / name).unlink(missing_ok=True)
        _write_json(progress_path, progress)

    ids = index["frame_id"].astype(np.int64).tolist()
    shape = (n,) + layout.FRAME_SHAPE
    for kind in kinds:
        _pack_kind(run, kind, ids, shape, chunk_frames, out_dir, progress, progress_path)

    np_tmp = out_dir / f".{POSES_FILE}.tmp"
    with open(np_tmp, "wb") as fh:
        np.save(fh, poses.array)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(np_tmp, out_dir / POSES_FILE)

    files = {}
    for kind in kinds:
        arr = np.load(out_dir / f"{kind}.npy", mmap_mode="r")
        files[kind] = {"file": f"{kind}.npy", "crc32": _crc(arr), "chunk_crc32": progress["chunks"][kind]}
    manifest = {
        "version": PACK_VERSION,
        "source": source,
        "info": run.info.as_row(),
        "n_frames": n,
        "frame_shape": list(layout.FRAME_SHAPE),
        "kinds": list(kinds),
        "files": files,
        "poses": {"file": POSES_FILE, "columns": list(poses.columns), "crc32": _crc(poses.array)},
    }
    _write_json(manifest_path, manifest)  # the completion marker, last
    progress_path.unlink(missing_ok=True)
    return open_packed(out_dir)


def _pack_kind(run: RunReader, kind: str, ids: list[int], shape, chunk_frames: int, out_dir: Path,
               progress: dict, progress_path: Path) -> None:
    final = out_dir / f"{kind}.npy"
    part = out_dir / f"{kind}.npy.part"
    done: list[int] = progress["chunks"][kind]
    if kind in progress["complete"] and final.exists():
        arr = np.load(final, mmap_mode="r")
        if arr.shape == shape and _verified(arr, done, chunk_frames) == len(done):
            return
        progress["complete"].remove(kind)
        os.replace(final, part)  # re-verify and refill the failing chunks in place
    mm = None
    if part.exists():
        try:
            mm = np.lib.format.open_memmap(part, mode="r+")
            if mm.shape != shape or mm.dtype != np.int8:
                mm = None
        except (ValueError, OSError):
            mm = None
    if mm is None:
        done.clear()
        mm = np.lib.format.open_memmap(part, mode="w+", dtype=np.int8, shape=shape)
    del done[_verified(mm, done, chunk_frames):]
    n_chunks = -(-shape[0] // chunk_frames)
    frames_dir = str(layout.lgpr_frame_path(run.dir, 0, kind).parent)  # plain strings: pathlib costs ~10 us/frame
    for c in range(len(done), n_chunks):
        lo, hi = c * chunk_frames, min(shape[0], (c + 1) * chunk_frames)
        _parse_chunk([f"{frames_dir}/{i}.{kind}" for i in ids[lo:hi]], mm[lo:hi])
        mm.flush()
        done.append(_crc(mm[lo:hi]))
        _write_json(progress_path, progress)
    mm.flush()
    del mm
    os.replace(part, final)
    progress["complete"].append(kind)
    _write_json(progress_path, progress)


def _verified(arr: np.ndarray, crcs: list[int], chunk_frames: int) -> int:
    """Number of leading chunks whose content matches the recorded CRCs."""
    for c, crc in enumerate(crcs):
        if _crc(arr[c * chunk_frames:(c + 1) * chunk_frames]) != crc:
            return c
    return len(crcs)


def open_packed(out_dir: Path | str, verify: bool = False) -> PackedRun:
    """Open a completed pack; raises GroundedFormatError if it is incomplete or inconsistent.

    ``verify`` recomputes the CRC32 of every array (reads everything once).
    """
    out_dir = Path(out_dir)
    path = out_dir / MANIFEST
    manifest = _read_json(path)
    if manifest is None:
        raise GroundedFormatError(path, "no readable manifest: the pack is incomplete or absent",
                                  expected="a directory completed by pack_run()")
    if manifest.get("version") != PACK_VERSION:
        raise GroundedFormatError(path, f"pack version {manifest.get('version')!r}", field="version",
                                  expected=f"version {PACK_VERSION} (re-run pack_run)")
    try:
        n = int(manifest["n_frames"])
        kinds = tuple(manifest["kinds"])
        pinfo = manifest["poses"]
        info = _info_from_row(manifest["info"])
        files = manifest["files"]
    except (KeyError, TypeError, ValueError) as e:
        raise GroundedFormatError(path, f"malformed manifest ({e!r})", expected="a manifest written by pack_run()") from None
    shape = (n,) + layout.FRAME_SHAPE
    for kind in kinds:
        f = out_dir / files[kind]["file"]
        try:
            arr = np.load(f, mmap_mode="r")
        except (FileNotFoundError, ValueError, OSError) as e:
            raise GroundedFormatError(f, f"packed frames unreadable ({e})", expected=f"{shape} int8 .npy") from None
        if arr.shape != shape or arr.dtype != np.int8:
            raise GroundedFormatError(f, f"array {arr.shape} {arr.dtype}", expected=f"{shape} int8 as in {MANIFEST}")
        if verify and _crc(arr) != files[kind]["crc32"]:
            raise GroundedFormatError(f, "CRC32 does not match the manifest", expected="unmodified packed frames")
    f = out_dir / pinfo["file"]
    try:
        poses = np.load(f)
    except (FileNotFoundError, ValueError, OSError) as e:
        raise GroundedFormatError(f, f"pose table unreadable ({e})", expected="the packed pose table") from None
    cols = tuple(pinfo["columns"])
    if poses.shape != (n, len(cols)):
        raise GroundedFormatError(f, f"pose array {poses.shape}", expected=f"({n}, {len(cols)}) as in {MANIFEST}")
    if verify and _crc(poses) != pinfo["crc32"]:
        raise GroundedFormatError(f, "CRC32 does not match the manifest", expected="unmodified pose table")
    return PackedRun(out_dir, info, kinds, Table(cols, poses, str(f)), manifest)
