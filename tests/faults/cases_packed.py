"""Fault cases of the packed GROUNDED store (src/data/grounded/packer.py, thesis 6.4.2): manifests with
missing, mistyped or non-UTF8 entries, a directory in place of the manifest, arrays cut short or
padded, chunk CRCs that do not match, a run of 0 frames, and seeded damage to the manifest and
the frame array."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from src.data.grounded import layout
from src.data.grounded.packer import open_packed, pack_run
from tests.faults import fuzz
from tests.faults.harness import Case
from tests.helpers.grounded import build_dataset

C = "packed"
N_FRAMES = 20
CHUNK = 8


def _pack(tmp: Path) -> Path:
    build_dataset(tmp / "ds", n_frames=N_FRAMES)
    pack_run(tmp / "ds", 1, tmp / "pack", kinds=("gmr", "gpr"), chunk_frames=CHUNK)
    return tmp / "pack"


def _edit(tmp: Path, change) -> Path:
    out = _pack(tmp)
    doc = json.loads((out / "manifest.json").read_text())
    change(doc)
    (out / "manifest.json").write_text(json.dumps(doc))
    return out


def _open_edited(change, verify=False):
    return lambda tmp: open_packed(_edit(tmp, change), verify=verify)


def _damage(name: str, how, verify=False):
    def run(tmp):
        out = _pack(tmp)
        path = out / name
        path.write_bytes(how(path.read_bytes()))
        return open_packed(out, verify=verify)
    return run


def _flip_last(blob: bytes) -> bytes:
    buf = bytearray(blob)
    buf[-1] ^= 0x55
    return bytes(buf)


def _zero_frames(tmp):
    _pack(tmp)
    frames_csv = layout.run_path(tmp / "ds", 2) / "lgpr" / "frames.csv"
    frames_csv.write_text(frames_csv.read_text().splitlines()[0] + "\n")
    return pack_run(tmp / "ds", 2, tmp / "pack2")


def _manifest_dir(tmp):
    out = _pack(tmp)
    (out / "manifest.json").unlink()
    (out / "manifest.json").mkdir()
    return open_packed(out)


def _pack_over_manifest_dir(tmp):
    build_dataset(tmp / "ds", n_frames=N_FRAMES)
    (tmp / "pack" / "manifest.json").mkdir(parents=True)
    return pack_run(tmp / "ds", 1, tmp / "pack")


def _non_utf8(tmp):
    out = _pack(tmp)
    (out / "manifest.json").write_bytes(b'{"version": 1, "info": "\xff\xfe"}')
    return open_packed(out)


def _gpr_missing(tmp):
    out = _pack(tmp)
    (out / "gpr.npy").unlink()
    return open_packed(out)


def _del(*keys):
    def change(doc):
        d = doc
        for k in keys[:-1]:
            d = d[k]
        del d[keys[-1]]
    return change


def _set(value, *keys):
    def change(doc):
        d = doc
        for k in keys[:-1]:
            d = d[k]
        d[keys[-1]] = value
    return change


def _result(packed):
    return {"gmr": np.asarray(packed.frames("gmr")), "gpr": np.asarray(packed.frames("gpr")),
            "poses": packed.poses.array}


def _good_check(packed):
    assert len(packed) == N_FRAMES and packed.frames("gmr").shape == (N_FRAMES,) + layout.FRAME_SHAPE


def cases() -> list[Case]:
    out = [
        Case(C, "pack_zero_frames", _zero_frames, mentions=("frames.csv",),
             finding="pack_run of 0 frames -> a memoryview TypeError"),
        Case(C, "manifest_without_file_entry", _open_edited(_del("files", "gpr")),
             mentions=("manifest.json", "files.gpr"), finding="A manifest without its file entry -> KeyError: 'gpr'"),
        Case(C, "manifest_without_poses", _open_edited(_del("poses")), mentions=("manifest.json", "poses")),
        Case(C, "manifest_non_utf8", _non_utf8, mentions=("manifest.json", "UTF-8"),
             finding="open_packed bare exceptions (non-UTF8)"),
        Case(C, "manifest_is_directory", _manifest_dir, mentions=("manifest.json", "directory"),
             finding="open_packed bare exceptions (directory in place of file)"),
        Case(C, "pack_over_manifest_directory", _pack_over_manifest_dir, mentions=("manifest.json", "directory")),
        Case(C, "manifest_truncated_json", _damage("manifest.json", lambda b: b[: len(b) // 2]),
             mentions=("manifest.json", "JSON")),
        Case(C, "manifest_top_level_list", _damage("manifest.json", lambda b: b"[1, 2]"),
             mentions=("manifest.json", "<root>")),
        Case(C, "manifest_n_frames_string", _open_edited(_set("20", "n_frames")), mentions=("manifest.json", "n_frames")),
        Case(C, "manifest_n_frames_bool", _open_edited(_set(True, "n_frames")), mentions=("manifest.json", "n_frames")),
        Case(C, "manifest_kinds_unknown", _open_edited(_set(["gmr", "xyz"], "kinds")),
             mentions=("manifest.json", "kinds")),
        Case(C, "manifest_file_escapes_dir", _open_edited(_set("../gmr.npy", "files", "gmr", "file")),
             mentions=("manifest.json", "files.gmr.file")),
        Case(C, "manifest_chunk_crc_count", _open_edited(lambda d: d["files"]["gmr"]["chunk_crc32"].pop()),
             mentions=("manifest.json", "files.gmr.chunk_crc32"), finding="chunk size mismatch detected"),
        Case(C, "manifest_chunk_frames_changed", _open_edited(_set(5, "source", "chunk_frames")),
             mentions=("manifest.json", "chunk_crc32"), finding="chunk size mismatch detected"),
        Case(C, "manifest_info_bad", _open_edited(_set({"run_id": "x"}, "info")), mentions=("manifest.json", "info")),
        Case(C, "manifest_columns_not_names", _open_edited(_set([1, 2], "poses", "columns")),
             mentions=("manifest.json", "poses.columns")),
        Case(C, "manifest_more_columns_than_poses", _open_edited(lambda d: d["poses"]["columns"].append("extra")),
             mentions=("poses.npy",)),
        Case(C, "gmr_truncated", _damage("gmr.npy", lambda b: b[:-369]), mentions=("gmr.npy", "truncated")),
        Case(C, "gmr_padded", _damage("gmr.npy", lambda b: b + b"\0" * 64), mentions=("gmr.npy", "longer")),
        Case(C, "gmr_garbage", _damage("gmr.npy", lambda b: b"not an npy file" * 10), mentions=("gmr.npy", "npy")),
        Case(C, "gmr_chunk_crc_mismatch", _damage("gmr.npy", _flip_last, verify=True),
             mentions=("gmr.npy", "chunk 2", "CRC32")),
        Case(C, "poses_truncated", _damage("poses.npy", lambda b: b[:-8]), mentions=("poses.npy", "truncated")),
        Case(C, "gpr_missing", _gpr_missing, mentions=("gpr.npy", "missing")),
        Case(C, "good_pack_opens_verified", lambda tmp: open_packed(_pack(tmp), verify=True), expect="safe",
             check=_good_check),
    ]
    out += fuzz.fuzz_cases(C, "fuzz_manifest", lambda tmp: _pack(tmp) / "manifest.json",
                           lambda p: _result(open_packed(p.parent)), fuzz.same_finite_arrays, seed=31)
    out += fuzz.fuzz_cases(C, "fuzz_gmr_npy_verified", lambda tmp: _pack(tmp) / "gmr.npy",
                           lambda p: _result(open_packed(p.parent, verify=True)), fuzz.same_finite_arrays, seed=32)
    return out


_PRISTINE: dict[str, Path] = {}


def _pack_copy(tmp: Path) -> Path:
    """A copy of one pack built once per process (the hypothesis tests build many)."""
    import shutil
    import tempfile

    if "pack" not in _PRISTINE or not _PRISTINE["pack"].is_dir():
        import atexit

        cache = Path(tempfile.mkdtemp(prefix="fault-pack-"))   # one pristine pack per process, removed at exit
        atexit.register(shutil.rmtree, cache, True)
        _PRISTINE["pack"] = _pack(cache)
    shutil.copytree(_PRISTINE["pack"], tmp / "pack")
    return tmp / "pack"


# (component, build(tmp) -> path, read(path), check(result, reference)) for test_fuzz_binary.py
FUZZ_TARGETS = {
    "packed_manifest": (C, lambda tmp: _pack_copy(tmp) / "manifest.json", lambda p: _result(open_packed(p.parent)),
                        fuzz.same_finite_arrays),
    "packed_gmr_chunks": (C, lambda tmp: _pack_copy(tmp) / "gmr.npy",
                          lambda p: _result(open_packed(p.parent, verify=True)), fuzz.same_finite_arrays),
    "packed_poses": (C, lambda tmp: _pack_copy(tmp) / "poses.npy",
                     lambda p: _result(open_packed(p.parent, verify=True)), fuzz.same_finite_arrays),
}
