"""BEV dataset format (thesis 4.3.2 data): writer/reader round trip, atomic manifest, reader errors on bad files."""

import json

import numpy as np
import pytest

from src.data.bev.frames import (CHANNELS, IGNORE_INDEX, BevDatasetWriter, BevFormatError, read_bev_dataset,
                                 read_manifest)

SHAPE = (8, 10)


def _frame(rng, nan_corner=True):
    bev = rng.random((len(CHANNELS), *SHAPE)).astype(np.float32)
    labels = rng.integers(0, 4, SHAPE).astype(np.uint8)
    if nan_corner:
        bev[:5, :2, :3] = np.nan
        labels[:2, :3] = IGNORE_INDEX
    return bev, labels


def _write(root, maps=(("m_train", "train", 3), ("m_held", "heldout", 2))):
    rng = np.random.default_rng(0)
    frames = {}
    with BevDatasetWriter(root, SHAPE, resolution_m=0.2, sdt_clip_m=15.0, generator={"seed": 1}) as w:
        for name, split, n in maps:
            w.begin_map(name, f"maps/{name}.osm", split)
            frames[name] = [_frame(rng) for _ in range(n)]
            for i, (bev, lab) in enumerate(frames[name]):
                w.append(name, bev, lab, timestamp=0.1 * i, x=float(i), y=-float(i), yaw=0.5 * i)
            w.end_map(name)
    return frames


def test_round_trip(tmp_path):
    frames = _write(tmp_path)
    ds = read_bev_dataset(tmp_path)
    assert ds.shape == SHAPE and ds.resolution_m == 0.2 and ds.channels == list(CHANNELS)
    assert ds.manifest["sdt_clip_m"] == 15.0 and ds.manifest["generator"] == {"seed": 1}
    assert [m.name for m in ds.split("train")] == ["m_train"] and [m.name for m in ds.split("heldout")] == ["m_held"]
    m = ds.maps["m_train"]
    assert isinstance(m.bev, np.memmap) and m.bev.dtype == np.float16 and m.bev.shape == (3, 6, *SHAPE)
    for i, (bev, lab) in enumerate(frames["m_train"]):
        np.testing.assert_array_equal(m.labels[i], lab)
        np.testing.assert_allclose(m.bev[i].astype(np.float32), bev.astype(np.float16).astype(np.float32))
        assert np.isnan(m.bev[i, 0, 0, 0]) and not np.isnan(m.bev[i, 5]).any()
    np.testing.assert_allclose(m.poses["yaw"], [0.0, 0.5, 1.0])
    np.testing.assert_array_equal(m.poses["frame"], [0, 1, 2])
    assert ds.manifest["maps"]["m_held"] == {"source": "maps/m_held.osm", "frames": 2, "split": "heldout"}


def test_interrupted_writer_leaves_no_manifest(tmp_path):
    rng = np.random.default_rng(0)
    with pytest.raises(RuntimeError):
        with BevDatasetWriter(tmp_path, SHAPE) as w:
            w.begin_map("a", "a.osm", "train")
            w.append("a", *_frame(rng), 0.0, 0.0, 0.0, 0.0)
            raise RuntimeError("killed")
    assert not (tmp_path / "manifest.json").exists()
    with pytest.raises(BevFormatError, match="no manifest"):
        read_bev_dataset(tmp_path)


def test_overwrite_removes_old_manifest_first(tmp_path):
    _write(tmp_path)
    with pytest.raises(FileExistsError):
        BevDatasetWriter(tmp_path, SHAPE)
    w = BevDatasetWriter(tmp_path, SHAPE, overwrite=True)
    assert not (tmp_path / "manifest.json").exists()  # incomplete until finalize
    w.write_map("m_train", *(np.stack(a) for a in zip(*[_frame(np.random.default_rng(1))])), [(0, 0, 0, 0)],
                "x.osm", "train")
    w.finalize()
    assert read_bev_dataset(tmp_path).manifest["maps"].keys() == {"m_train"}


def test_writer_rejects_bad_frames(tmp_path):
    rng = np.random.default_rng(0)
    w = BevDatasetWriter(tmp_path, SHAPE)
    w.begin_map("a", "a.osm", "train")
    bev, lab = _frame(rng)
    with pytest.raises(ValueError, match="bev shape"):
        w.append("a", bev[:5], lab, 0, 0, 0, 0)
    bad = bev.copy()
    bad[5, 0, 0] = np.nan
    with pytest.raises(ValueError, match="sdt"):
        w.append("a", bad, lab, 0, 0, 0, 0)
    with pytest.raises(ValueError, match="labels outside"):
        w.append("a", bev, np.full(SHAPE, 7, np.uint8), 0, 0, 0, 0)
    with pytest.raises(ValueError, match="split"):
        w.begin_map("b", "b.osm", "test")


def _edit_manifest(root, **changes):
    path = root / "manifest.json"
    m = json.loads(path.read_text())
    m.update(changes)
    path.write_text(json.dumps(m))


@pytest.mark.parametrize("changes, match", [
    ({"format": "other"}, "'format'"),
    ({"version": 2}, "'version'"),
    ({"shape": [8]}, "'shape'"),
    ({"resolution_m": -1}, "'resolution_m'"),
    ({"channels": ["intensity", "height"]}, "'channels'"),
    ({"maps": {"m_train": {"source": "x", "frames": 3, "split": "bogus"}}}, "maps.m_train.split"),
])
def test_reader_rejects_bad_manifest(tmp_path, changes, match):
    _write(tmp_path)
    _edit_manifest(tmp_path, **changes)
    with pytest.raises(BevFormatError, match=match) as err:
        read_bev_dataset(tmp_path)
    assert "manifest.json" in str(err.value)


def test_reader_rejects_invalid_json(tmp_path):
    _write(tmp_path)
    (tmp_path / "manifest.json").write_text("{not json")
    with pytest.raises(BevFormatError, match="not valid JSON"):
        read_manifest(tmp_path)


def test_reader_rejects_wrong_array_shape_and_dtype(tmp_path):
    _write(tmp_path)
    np.save(tmp_path / "m_train" / "bev.npy", np.zeros((3, 6, 8, 9), np.float16))
    with pytest.raises(BevFormatError, match=r"m_train/bev.npy: shape \(3, 6, 8, 9\)"):
        read_bev_dataset(tmp_path)
    np.save(tmp_path / "m_train" / "bev.npy", np.zeros((3, 6, *SHAPE), np.float32))
    with pytest.raises(BevFormatError, match="dtype float32"):
        read_bev_dataset(tmp_path)


def test_reader_rejects_out_of_range_labels_and_frame_count(tmp_path):
    _write(tmp_path)
    labels = np.load(tmp_path / "m_held" / "labels.npy")
    labels[1, 3, 3] = 9
    np.save(tmp_path / "m_held" / "labels.npy", labels)
    with pytest.raises(BevFormatError, match="labels.npy: frame 1 has label 9"):
        read_bev_dataset(tmp_path)
    _write(tmp_path / "again")
    _edit_manifest(tmp_path / "again", maps={"m_train": {"source": "x", "frames": 4, "split": "train"}})
    with pytest.raises(BevFormatError, match="shape"):
        read_bev_dataset(tmp_path / "again")


def test_reader_rejects_bad_poses(tmp_path):
    _write(tmp_path)
    (tmp_path / "m_train" / "poses.csv").write_text("frame,t,x,y,yaw\n0,0,0,0,0\n")
    with pytest.raises(BevFormatError, match="poses.csv: header"):
        read_bev_dataset(tmp_path)
