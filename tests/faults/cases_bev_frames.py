"""Fault cases of the BEV segmentation dataset reader (src/data/bev/frames.py, thesis 4.3.2): manifests
with NaN / zero / negative resolutions, NaN poses, non-UTF8 or directory ``poses.csv`` / manifest,
arrays cut short or padded, and seeded damage to the manifest, the pose file and the label array."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from src.data.bev.frames import CHANNELS, BevDatasetWriter, read_bev_dataset
from tests.faults import fuzz
from tests.faults.harness import Case

C = "bev_frames"
SHAPE = (6, 8)
N = 3


def _write(tmp: Path) -> Path:
    root = tmp / "bev"
    rng = np.random.default_rng(0)
    with BevDatasetWriter(root, SHAPE, resolution_m=0.2, sdt_clip_m=15.0) as w:
        w.begin_map("m", "maps/m.osm", "train")
        for i in range(N):
            bev = rng.random((len(CHANNELS), *SHAPE)).astype(np.float32)
            w.append("m", bev, rng.integers(0, 4, SHAPE).astype(np.uint8), 0.1 * i, float(i), -float(i), 0.1 * i)
        w.end_map("m")
    return root


def _manifest(change):
    def run(tmp):
        root = _write(tmp)
        doc = json.loads((root / "manifest.json").read_text())
        change(doc)
        (root / "manifest.json").write_text(json.dumps(doc))  # json writes NaN / Infinity as such
        return read_bev_dataset(root)
    return run


def _manifest_bytes(blob: bytes):
    def run(tmp):
        root = _write(tmp)
        (root / "manifest.json").write_bytes(blob)
        return read_bev_dataset(root)
    return run


def _set(key, value):
    def change(doc):
        doc[key] = value
    return change


def _poses(text: str | bytes):
    def run(tmp):
        root = _write(tmp)
        path = root / "m" / "poses.csv"
        path.write_bytes(text.encode() if isinstance(text, str) else text)
        return read_bev_dataset(root)
    return run


def _pose_rows(*rows):
    return "frame,timestamp,x,y,yaw\n" + "".join(r + "\n" for r in rows)


def _dir_in_place(rel: str):
    def run(tmp):
        root = _write(tmp)
        path = root / rel
        path.unlink()
        path.mkdir()
        return read_bev_dataset(root)
    return run


def _array(name: str, how):
    def run(tmp):
        root = _write(tmp)
        path = root / "m" / name
        path.write_bytes(how(path.read_bytes()))
        return read_bev_dataset(root)
    return run


def _result(ds):
    m = ds.maps["m"]
    return {"bev": np.asarray(m.bev, dtype=np.float32), "labels": np.asarray(m.labels),
            "poses": np.column_stack([m.poses[k] for k in ("timestamp", "x", "y", "yaw")])}


def _check_result(result, reference):
    fuzz.same_finite_arrays({k: v for k, v in result.items() if k != "bev"},
                            {k: v for k, v in reference.items() if k != "bev"})
    assert result["bev"].shape == reference["bev"].shape, "bev shape changed"


def _good_check(ds):
    assert len(ds.maps["m"]) == N and np.isfinite(ds.maps["m"].poses["x"]).all()


def cases() -> list[Case]:
    nan_res = "BEV frames with NaN resolution or poses"
    out = [
        Case(C, "resolution_nan", _manifest(_set("resolution_m", float("nan"))),
             mentions=("manifest.json", "resolution_m"), finding=nan_res),
        Case(C, "resolution_zero", _manifest(_set("resolution_m", 0)), mentions=("manifest.json", "resolution_m")),
        Case(C, "resolution_negative", _manifest(_set("resolution_m", -0.2)), mentions=("manifest.json", "resolution_m")),
        Case(C, "resolution_inf", _manifest(_set("resolution_m", float("inf"))),
             mentions=("manifest.json", "resolution_m")),
        Case(C, "resolution_huge_int", _manifest(_set("resolution_m", 10 ** 400)),
             mentions=("manifest.json", "resolution_m")),
        Case(C, "sdt_clip_nan", _manifest(_set("sdt_clip_m", float("nan"))), mentions=("manifest.json", "sdt_clip_m")),
        Case(C, "resolution_string", _manifest(_set("resolution_m", "0.2")), mentions=("manifest.json", "resolution_m")),
        Case(C, "pose_x_nan", _poses(_pose_rows("0,0.0,nan,0,0", "1,0.1,1,-1,0.1", "2,0.2,2,-2,0.2")),
             mentions=("poses.csv", "'x'"), finding=nan_res),
        Case(C, "pose_yaw_inf", _poses(_pose_rows("0,0.0,0,0,0", "1,0.1,1,-1,inf", "2,0.2,2,-2,0.2")),
             mentions=("poses.csv", "'yaw'")),
        Case(C, "pose_x_1e300", _poses(_pose_rows("0,0.0,0,0,0", "1,0.1,1e300,-1,0.1", "2,0.2,2,-2,0.2")),
             mentions=("poses.csv", "'x'")),
        Case(C, "poses_non_utf8", _poses(b"frame,timestamp,x,y,yaw\n0,0,\xff\xfe,0,0\n"),
             mentions=("poses.csv", "UTF-8"), finding="BEV poses.csv bare exceptions (non-UTF8)"),
        Case(C, "poses_directory", _dir_in_place("m/poses.csv"), mentions=("poses.csv", "directory"),
             finding="BEV poses.csv bare exceptions (directory in place of file)"),
        Case(C, "poses_short", _poses(_pose_rows("0,0.0,0,0,0", "1,0.1,1,-1,0.1")), mentions=("poses.csv", "2 pose rows")),
        Case(C, "poses_text_value", _poses(_pose_rows("0,0.0,0,0,0", "1,0.1,one,-1,0.1", "2,0.2,2,-2,0.2")),
             mentions=("poses.csv",)),
        Case(C, "manifest_directory", _dir_in_place("manifest.json"), mentions=("manifest.json", "directory")),
        Case(C, "manifest_non_utf8", _manifest_bytes(b'{"format": "\xff"}'), mentions=("manifest.json", "UTF-8")),
        Case(C, "bev_truncated", _array("bev.npy", lambda b: b[:-100]), mentions=("bev.npy",)),
        Case(C, "bev_padded", _array("bev.npy", lambda b: b + b"\0" * 96), mentions=("bev.npy", "longer")),
        Case(C, "labels_truncated", _array("labels.npy", lambda b: b[:-5]), mentions=("labels.npy",)),
        Case(C, "labels_out_of_range", _array("labels.npy", lambda b: b[:-1] + b"\x07"), mentions=("labels.npy", "label 7")),
        Case(C, "good_dataset_reads", lambda tmp: read_bev_dataset(_write(tmp)), expect="safe", check=_good_check),
    ]
    out += fuzz.fuzz_cases(C, "fuzz_manifest", lambda tmp: _write(tmp) / "manifest.json",
                           lambda p: _result(read_bev_dataset(p.parent)), _check_result, seed=41)
    out += fuzz.fuzz_cases(C, "fuzz_poses_csv", lambda tmp: _write(tmp) / "m" / "poses.csv",
                           lambda p: _result(read_bev_dataset(p.parent.parent)), _check_result, seed=42)
    out += fuzz.fuzz_cases(C, "fuzz_labels_npy", lambda tmp: _write(tmp) / "m" / "labels.npy",
                           lambda p: _result(read_bev_dataset(p.parent.parent)), _check_result, seed=44,
                           n_flips=3, n_truncations=3)
    return out
