"""The GROUNDED packer is resumable and atomic: an interrupted pack never looks complete and a
rerun resumes from the last verified chunk to the same bytes (thesis 5.6.3; ARCHITECTURE.md,
Errors and safety)."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

import src.data.grounded.packer as packer
from src.data.grounded.errors import GroundedFormatError
from src.data.grounded.packer import open_packed, pack_run
from tests.helpers.grounded import build_dataset

CHUNK = 16
N_FRAMES = 40  # 3 chunks per kind
KINDS = ("gmr", "raw")


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    root = tmp_path_factory.mktemp("grounded_pack_src")
    build_dataset(root, n_frames=N_FRAMES)
    ref = pack_run(root, 1, tmp_path_factory.mktemp("ref"), kinds=KINDS, chunk_frames=CHUNK)
    return root, ref


class Interrupt(RuntimeError):
    pass


def counting_parser(monkeypatch, fail_on=None):
    """Wrap packer._parse_chunk; count calls and raise Interrupt on call number ``fail_on``."""
    real = packer._parse_chunk
    calls = []

    def wrapped(paths, out):
        calls.append(len(paths))
        if fail_on is not None and len(calls) == fail_on:
            out[: len(paths) // 2] = 0  # a half-written chunk, as a kill mid-chunk would leave
            raise Interrupt("killed")
        real(paths, out)

    monkeypatch.setattr(packer, "_parse_chunk", wrapped)
    return calls


def assert_same(packed, ref):
    for k in KINDS:
        np.testing.assert_array_equal(packed.frames(k), ref.frames(k))
    assert packed.poses.equals(ref.poses)
    assert packed.manifest["files"] == ref.manifest["files"]


@pytest.mark.parametrize("fail_on", [2, 5])  # inside the first kind; inside the second kind
def test_interrupted_pack_resumes_to_identical_content(source, tmp_path, monkeypatch, fail_on):
    root, ref = source
    out = tmp_path / "pack"
    counting_parser(monkeypatch, fail_on)
    with pytest.raises(Interrupt):
        pack_run(root, 1, out, kinds=KINDS, chunk_frames=CHUNK)
    assert not (out / "manifest.json").exists()
    with pytest.raises(GroundedFormatError, match="incomplete"):
        open_packed(out)
    progress = json.loads((out / "progress.json").read_text())
    done = sum(len(v) for v in progress["chunks"].values())
    assert done == fail_on - 1

    monkeypatch.undo()
    calls = counting_parser(monkeypatch)
    packed = pack_run(root, 1, out, kinds=KINDS, chunk_frames=CHUNK)
    assert len(calls) == 2 * 3 - done  # only the chunks not yet completed were parsed
    assert_same(packed, ref)
    assert_same(open_packed(out, verify=True), ref)
    assert not (out / "progress.json").exists()
    assert sorted(p.name for p in out.iterdir()) == ["gmr.npy", "gpr.npy", "manifest.json", "poses.npy"]


def test_corrupted_completed_chunk_is_redone(source, tmp_path, monkeypatch):
    root, ref = source
    out = tmp_path / "pack"
    counting_parser(monkeypatch, fail_on=3)
    with pytest.raises(Interrupt):
        pack_run(root, 1, out, kinds=KINDS, chunk_frames=CHUNK)
    part = np.lib.format.open_memmap(out / "gmr.npy.part", mode="r+")
    part[CHUNK + 1] ^= 1  # damage chunk 1, recorded as complete
    part.flush()
    del part
    monkeypatch.undo()
    calls = counting_parser(monkeypatch)
    packed = pack_run(root, 1, out, kinds=KINDS, chunk_frames=CHUNK)
    assert len(calls) == 2 + 3  # chunks 1, 2 of gmr and all of raw
    assert_same(packed, ref)


def test_stale_manifest_is_redone(source, tmp_path, monkeypatch):
    root, ref = source
    ds_root = tmp_path / "ds"
    shutil.copytree(root, ds_root)
    out = tmp_path / "pack"
    pack_run(ds_root, 1, out, kinds=KINDS, chunk_frames=CHUNK)
    frames_csv = ds_root / "runs" / "run_0001" / "lgpr" / "frames.csv"
    lines = frames_csv.read_text().splitlines()
    fields = lines[2].split(",")
    fields[1] = repr(float(fields[1]) + 1e-4)  # still increasing, but the source changed
    lines[2] = ",".join(fields)
    frames_csv.write_text("\n".join(lines) + "\n")
    calls = counting_parser(monkeypatch)
    packed = pack_run(ds_root, 1, out, kinds=KINDS, chunk_frames=CHUNK)
    assert len(calls) == 6
    assert packed.poses["timestamp"][1] == ref.poses["timestamp"][1] + 1e-4
    for k in KINDS:
        np.testing.assert_array_equal(packed.frames(k), ref.frames(k))


def test_tampered_pack_is_refused_then_redone(source, tmp_path, monkeypatch):
    root, ref = source
    out = tmp_path / "pack"
    shutil.copytree(ref.out_dir, out)
    manifest = json.loads((out / "manifest.json").read_text())
    manifest["n_frames"] = 41
    (out / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(GroundedFormatError, match=r"\(41, 11, 369\)"):
        open_packed(out)
    manifest["n_frames"] = 40
    (out / "manifest.json").write_text(json.dumps(manifest))
    mm = np.load(out / "gpr.npy", mmap_mode="r+")
    mm[0, 0, 0] ^= 1
    mm.flush()
    del mm
    open_packed(out)  # the cheap check passes ...
    with pytest.raises(GroundedFormatError, match="CRC32"):
        open_packed(out, verify=True)  # ... the full check does not
    (out / "manifest.json").write_text("{not json")
    with pytest.raises(GroundedFormatError, match="incomplete"):
        open_packed(out)
    calls = counting_parser(monkeypatch)
    assert_same(pack_run(root, 1, out, kinds=KINDS, chunk_frames=CHUNK), ref)
    assert len(calls) == 6


def test_open_packed_on_empty_dir(tmp_path):
    with pytest.raises(GroundedFormatError, match="manifest"):
        open_packed(tmp_path)


def test_pack_fails_early_when_frames_leave_gps_span(source, tmp_path, monkeypatch):
    root, _ = source
    ds_root = tmp_path / "ds"
    shutil.copytree(root, ds_root)
    gps = ds_root / "runs" / "run_0001" / "gps" / "gps.csv"
    lines = gps.read_text().splitlines()
    gps.write_text("\n".join(lines[:70]) + "\n")  # GPS ends (t0 + 0.68 s) before the last frames
    calls = counting_parser(monkeypatch)
    with pytest.raises(GroundedFormatError, match="outside the GPS span"):
        pack_run(ds_root, 1, tmp_path / "pack", kinds=KINDS, chunk_frames=CHUNK)
    assert calls == []
    flagged = pack_run(ds_root, 1, tmp_path / "pack", kinds=KINDS, chunk_frames=CHUNK, outside="flag")
    assert "in_span" in flagged.poses and flagged.poses["in_span"].min() == 0.0
