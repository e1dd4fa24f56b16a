"""Readers: real SemanticKITTI scans (rings and non-returns recovered) and clear errors on bad files
(ARCHITECTURE.md, Errors and safety)."""

import numpy as np
import pytest

from src.data.lidar.errors import LidarFormatError
from src.data.lidar.labels import read_label_file, write_label_file
from src.data.lidar.pcd import read_scan_pcd, write_scan_pcd
from src.data.lidar.semantickitti import read_bin, read_semantickitti


def test_real_scan_rings_and_labels(real_dir):
    scan = read_semantickitti(real_dir / "000000.bin", real_dir / "000000.label")
    real = scan.returned
    assert real.sum() == 124668 and scan.ring.max() == 63
    counts = np.bincount(scan.ring[real], minlength=64)
    assert counts.min() > 900  # 64 full rings, none empty or merged
    # ring order follows elevation: top laser first
    el = np.arctan2(scan.xyz[real, 2], np.hypot(scan.xyz[real, 0], scan.xyz[real, 1]))
    med = [np.median(el[scan.ring[real] == r]) for r in range(64)]
    assert np.corrcoef(med, -np.arange(64))[0, 1] > 0.98
    sem = read_label_file(real_dir / "000000.label", 124668)
    assert (scan.label[real] == 1).sum() == np.isin(sem, (40, 44, 60)).sum()
    assert (~real).sum() > 0 and np.all(scan.label[~real] == -1)  # recovered non-returns are not scored


def test_bin_size_not_multiple_of_16(tmp_path):
    path = tmp_path / "bad.bin"
    path.write_bytes(b"\0" * 20)
    with pytest.raises(LidarFormatError, match=r"bad\.bin.*multiple of 16"):
        read_bin(path)


def test_empty_bin(tmp_path):
    path = tmp_path / "empty.bin"
    path.write_bytes(b"")
    with pytest.raises(LidarFormatError, match=r"empty\.bin.*empty scan"):
        read_bin(path)


def test_nan_and_inf_coordinates(tmp_path):
    pts = np.ones((10, 4), np.float32)
    pts[3, 1], pts[5, 0] = np.nan, np.inf
    path = tmp_path / "nan.bin"
    pts.tofile(path)
    with pytest.raises(LidarFormatError, match=r"nan\.bin.*2 points with NaN or infinite"):
        read_bin(path)


def test_label_file_of_another_length(tmp_path):
    pts = np.ones((10, 4), np.float32)
    pts.tofile(tmp_path / "s.bin")
    write_label_file(tmp_path / "s.label", np.full(9, 40))
    with pytest.raises(LidarFormatError, match=r"s\.label.*9 labels for a scan of 10 points"):
        read_semantickitti(tmp_path / "s.bin", tmp_path / "s.label")


def test_pcd_roundtrip_and_bad_pcd(tmp_path):
    rng = np.random.default_rng(0)
    xyz = rng.normal(size=(64 * 4, 3)).astype(np.float32)
    ring = np.repeat(np.arange(64), 4)
    returned = rng.random(256) > 0.2
    xyz[~returned] = 0
    write_scan_pcd(tmp_path / "a.pcd", xyz, rng.random(256).astype(np.float32), ring, returned, 4, 64)
    write_label_file(tmp_path / "a.label", np.where(returned, 40, 0))
    scan = read_scan_pcd(tmp_path / "a.pcd", tmp_path / "a.label")
    assert np.allclose(scan.xyz, xyz) and np.array_equal(scan.returned, returned) and np.array_equal(scan.ring, ring)
    assert np.array_equal(scan.label, np.where(returned, 1, -1))
    (tmp_path / "junk.pcd").write_text("not a pcd")
    with pytest.raises(LidarFormatError, match="junk.pcd"):
        read_scan_pcd(tmp_path / "junk.pcd")
    nan = xyz.copy()
    nan[0] = np.nan
    write_scan_pcd(tmp_path / "n.pcd", nan, np.zeros(256, np.float32), ring, np.ones(256, bool), 4, 64)
    with pytest.raises(LidarFormatError, match=r"n\.pcd.*NaN"):
        read_scan_pcd(tmp_path / "n.pcd")
    write_scan_pcd(tmp_path / "e.pcd", xyz, np.zeros(256, np.float32), ring, np.zeros(256, bool), 4, 64)
    with pytest.raises(LidarFormatError, match=r"e\.pcd.*empty scan"):
        read_scan_pcd(tmp_path / "e.pcd")
