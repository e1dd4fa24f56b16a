"""Pack a GROUNDED run into memory-mappable arrays (thesis 6.4.2, 5.6.3).

Reading ~100k small CSV frame files per run is too slow for training, so a run is converted once
into ``{kind}.npy`` (N, 11, 369) int8 per frame kind plus ``poses.npy`` (ground truth per frame,
columns listed in the manifest), in an ``out_dir`` the caller chooses (the dataset root may be
read-only).

Resumable: frames are parsed in chunks; after each chunk the memory map is flushed and
``progress.json`` (atomically replaced) records the chunk's CRC32. An interrupted pack resumes at
the first chunk whose recorded CRC does not verify.
Atomic: arrays are filled under ``*.part`` names; ``manifest.json`` is written last
(``src.utils.atomic``). ``open_packed`` refuses a directory without a valid manifest, and
``pack_run`` deletes a manifest whose source fingerprint (run, frames.csv, gps.csv, kinds,
chunking) no longer matches before redoing the pack, so nothing half-done ever looks complete.
``open_packed`` checks every manifest field it uses (type and value, named in the error), that
each chunk CRC list matches the chunking, and that every ``.npy`` is exactly as long as its header
says (a truncated or padded copy is refused); ``verify=True`` also names the first bad chunk.
``pack_run`` first restores a run that a killed ``overwrite=True`` left in ``.old-*``
(``writer.recover_interrupted_runs``) and refuses a run of 0 frames.
"""

from __future__ import annotations

import hashlib
import json
import os
import tokenize
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from src.data.grounded import layout
from src.data.grounded.csvio import Table, read_lgpr_frame
from src.data.grounded.errors import GroundedFormatError
from src.data.grounded.layout import RunInfo
from src.data.grounded.reader import GroundedDataset, RunReader, frame_kind
from src.data.grounded.writer import recover_interrupted_runs
from src.utils.atomic import atomic_open, atomic_write_bytes

PACK_VERSION = 1
MANIFEST = "manifest.json"
PROGRESS = "progress.json"
POSES_FILE = "poses.npy"
# what numpy's .npy header parser raises on a damaged header (it tokenizes and evaluates a dict literal)
_NPY_HEADER_ERRORS = (ValueError, OSError, SyntaxError, TypeError, EOFError, KeyError, tokenize.TokenError,
                      RecursionError, MemoryError)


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
    """A JSON object the packer wrote, or None when it is absent or damaged (then it is redone)."""
    try:
        doc = json.loads(path.read_bytes().decode("utf-8"))
    except (FileNotFoundError, ValueError):  # UnicodeDecodeError and JSONDecodeError are ValueErrors
        return None
    except IsADirectoryError:
        raise GroundedFormatError(path, "is a directory", expected="a JSON file written by pack_run()") from None
    return doc if isinstance(doc, dict) else None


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
    recover_interrupted_runs(ds.root)  # a run killed mid-overwrite is restored before it is read
    run = ds.run(run_id)
    index = run.lgpr_index()
    n = len(index)
    if n == 0:
        raise GroundedFormatError(run.dir / "lgpr" / "frames.csv", f"run {run.info.run_id} has 0 LGPR frames",
                                  expected="at least one frame to pack")
    source = _fingerprint(run, n, kinds, chunk_frames, outside)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)

    manifest_path = out_dir / MANIFEST
    if manifest_path.is_dir():
        raise GroundedFormatError(manifest_path, "is a directory", expected="the pack's JSON manifest file (or nothing)")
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

    with atomic_open(out_dir / POSES_FILE, "wb") as fh:
        np.save(fh, np.ascontiguousarray(poses.array, dtype=np.float64))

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


def _manifest_error(path: Path, problem: str, field: str | None = None, expected: str | None = None):
    return GroundedFormatError(path, problem, field=field, expected=expected or "a manifest written by pack_run()")


def _load_manifest(path: Path) -> dict:
    """``manifest.json`` as a dict; GroundedFormatError for a missing, unreadable or non-JSON file."""
    if path.is_dir():
        raise _manifest_error(path, "is a directory", expected="the pack's JSON manifest file")
    if not path.is_file():
        raise _manifest_error(path, "no readable manifest: the pack is incomplete or absent",
                              expected="a directory completed by pack_run()")
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as e:
        raise _manifest_error(path, f"not UTF-8 text (byte {e.start})", expected="a JSON manifest") from None
    except OSError as e:
        raise _manifest_error(path, f"unreadable ({e.strerror or e})") from None
    try:
        doc = json.loads(text)
    except ValueError as e:
        raise _manifest_error(path, f"not JSON ({e}); the pack is incomplete or damaged",
                              expected="a JSON manifest written by pack_run()") from None
    if not isinstance(doc, dict):
        raise _manifest_error(path, f"top level is {type(doc).__name__}", field="<root>", expected="a JSON object")
    return doc


def _get(path: Path, doc: dict, key: str, kind, what: str, where: str = ""):
    name = f"{where}{key}"
    if not isinstance(doc, dict) or key not in doc:
        raise _manifest_error(path, "is missing", field=name, expected=what)
    value = doc[key]
    if not isinstance(value, kind) or isinstance(value, bool):
        raise _manifest_error(path, f"is {value!r:.80}", field=name, expected=what)
    return value


def _plain_name(path: Path, value: str, field: str) -> str:
    if not value or "/" in value or "\\" in value or value in (".", ".."):
        raise _manifest_error(path, f"is {value!r}", field=field, expected="a file name inside the pack directory")
    return value


def _open_npy(path: Path, shape: tuple, dtype: np.dtype, manifest: Path, mmap: bool) -> np.ndarray:
    """The .npy at ``path``, of exactly ``shape`` / ``dtype`` and exactly the size its header implies."""
    what = f"a {shape} {np.dtype(dtype)} .npy as in {manifest.name}"
    if not path.is_file():
        raise GroundedFormatError(path, "missing" + (" (a directory)" if path.is_dir() else ""), expected=what)
    try:
        with open(path, "rb") as fh:
            version = np.lib.format.read_magic(fh)
            read_header = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
            got_shape, fortran, got_dtype = read_header(fh, max_header_size=1 << 16)
            offset = fh.tell()
    except _NPY_HEADER_ERRORS as e:
        raise GroundedFormatError(path, f"not a readable .npy file ({type(e).__name__}: {e})", expected=what) from None
    if got_shape != tuple(shape) or got_dtype != np.dtype(dtype) or fortran:
        raise GroundedFormatError(path, f"array {got_shape} {got_dtype}{' (Fortran order)' if fortran else ''}",
                                  expected=what)
    size, want = path.stat().st_size, offset + int(np.prod(shape, dtype=np.int64)) * np.dtype(dtype).itemsize
    if size != want:
        raise GroundedFormatError(path, f"{size} bytes, {'truncated' if size < want else 'longer than its header'}"
                                  f" (the header needs {want})", expected=what)
    if mmap and want > offset:
        return np.load(path, mmap_mode="r")
    return np.load(path, allow_pickle=False)


def open_packed(out_dir: Path | str, verify: bool = False) -> PackedRun:
    """Open a completed pack; raises GroundedFormatError naming the manifest field or the array
    file when it is incomplete or inconsistent (missing / mistyped entries, arrays of another
    shape or size than the manifest says, a chunk CRC list that does not match the chunking).

    ``verify`` recomputes the CRC32 of every chunk and array (reads everything once).
    """
    out_dir = Path(out_dir)
    path = out_dir / MANIFEST
    manifest = _load_manifest(path)
    version = manifest.get("version")
    if version != PACK_VERSION or isinstance(version, bool):
        raise GroundedFormatError(path, f"pack version {version!r}", field="version",
                                  expected=f"version {PACK_VERSION} (re-run pack_run)")
    n = _get(path, manifest, "n_frames", int, "a frame count >= 1")
    if n < 1:
        raise _manifest_error(path, f"is {n}", field="n_frames", expected="a frame count >= 1")
    frame_shape = _get(path, manifest, "frame_shape", list, f"{list(layout.FRAME_SHAPE)}")
    if frame_shape != list(layout.FRAME_SHAPE):
        raise _manifest_error(path, f"is {frame_shape!r:.80}", field="frame_shape", expected=f"{list(layout.FRAME_SHAPE)}")
    kinds_raw = _get(path, manifest, "kinds", list, "a non-empty list of 'gmr' / 'gpr'")
    try:
        kinds = tuple(frame_kind(k) for k in kinds_raw) if kinds_raw else None
    except (ValueError, TypeError):
        kinds = None
    if not kinds or len(set(kinds)) != len(kinds):
        raise _manifest_error(path, f"is {kinds_raw!r:.80}", field="kinds", expected="a non-empty list of 'gmr' / 'gpr'")
    info_row = _get(path, manifest, "info", dict, "the run's runs.csv row")
    try:
        info = _info_from_row(info_row).validate()
    except (KeyError, TypeError, ValueError, AttributeError) as e:
        raise _manifest_error(path, f"is not a runs.csv row ({e})", field="info", expected="the run's runs.csv row") from None
    source = _get(path, manifest, "source", dict, "the pack's source fingerprint")
    chunk_frames = _get(path, source, "chunk_frames", int, "an integer >= 1", "source.")
    if chunk_frames < 1:
        raise _manifest_error(path, f"is {chunk_frames}", field="source.chunk_frames", expected="an integer >= 1")
    n_chunks = -(-n // chunk_frames)
    files = _get(path, manifest, "files", dict, "an entry {file, crc32, chunk_crc32} per kind")
    shape = (n,) + layout.FRAME_SHAPE
    arrays = {}
    for kind in kinds:
        entry = _get(path, files, kind, dict, "{file, crc32, chunk_crc32}", "files.")
        fname = _plain_name(path, _get(path, entry, "file", str, "a file name", f"files.{kind}."), f"files.{kind}.file")
        crc = _get(path, entry, "crc32", int, "a CRC32 (integer)", f"files.{kind}.")
        chunk_crcs = _get(path, entry, "chunk_crc32", list, f"{n_chunks} chunk CRC32s", f"files.{kind}.")
        if len(chunk_crcs) != n_chunks or not all(isinstance(c, int) and not isinstance(c, bool) for c in chunk_crcs):
            raise _manifest_error(path, f"has {len(chunk_crcs)} entries but {n} frames in chunks of {chunk_frames} "
                                  f"make {n_chunks}", field=f"files.{kind}.chunk_crc32",
                                  expected=f"{n_chunks} integer CRC32s (one per chunk)")
        f = out_dir / fname
        arr = _open_npy(f, shape, np.dtype(np.int8), path, mmap=True)
        if verify:
            bad = next((c for c, want in enumerate(chunk_crcs)
                        if _crc(arr[c * chunk_frames:(c + 1) * chunk_frames]) != want), None)
            if bad is not None:
                raise GroundedFormatError(f, f"chunk {bad} (frames {bad * chunk_frames}..{min(n, (bad + 1) * chunk_frames) - 1}) "
                                          f"CRC32 does not match the manifest", expected="unmodified packed frames")
            if _crc(arr) != crc:
                raise GroundedFormatError(f, "CRC32 does not match the manifest", expected="unmodified packed frames")
        arrays[kind] = arr
    pinfo = _get(path, manifest, "poses", dict, "{file, columns, crc32}")
    pname = _plain_name(path, _get(path, pinfo, "file", str, "a file name", "poses."), "poses.file")
    cols_raw = _get(path, pinfo, "columns", list, "a list of column names", "poses.")
    if not cols_raw or not all(isinstance(c, str) for c in cols_raw) or len(set(cols_raw)) != len(cols_raw):
        raise _manifest_error(path, f"is {cols_raw!r:.80}", field="poses.columns", expected="distinct column names")
    pcrc = _get(path, pinfo, "crc32", int, "a CRC32 (integer)", "poses.")
    cols = tuple(cols_raw)
    f = out_dir / pname
    poses = _open_npy(f, (n, len(cols)), np.dtype(np.float64), path, mmap=False)
    if verify and _crc(poses) != pcrc:
        raise GroundedFormatError(f, "CRC32 does not match the manifest", expected="unmodified pose table")
    return PackedRun(out_dir, info, kinds, Table(cols, poses, str(f)), manifest)
