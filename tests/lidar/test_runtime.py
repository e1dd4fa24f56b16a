"""The car's road segmenter: ONNX SVM / PointNet on raw scans, real SemanticKITTI input, bad input never raises."""

import numpy as np
import pytest
import torch

from src.evaluation.metrics.road_segmentation import Counts
from src.data.lidar.semantickitti import read_semantickitti
from src.learning.onnx_export import export_onnx
from src.learning.road_segmentation.module import RoadNetModule, RoadSVMModule
from src.runtime.onnx_model import ModelMetadataError
from src.runtime.maplite.perception.road_segmenter import RoadSegmenter


@pytest.fixture(scope="module")
def real_scan(real_dir):
    return read_semantickitti(real_dir / "000000.bin", real_dir / "000000.label")


@pytest.fixture(scope="module")
def svm_module(real_scan):
    from src.runtime.maplite.perception.road_features import road_features

    module = RoadSVMModule()
    f = road_features(real_scan.xyz, real_scan.intensity, real_scan.ring, real_scan.returned)
    module.fit_svm([{"features": torch.from_numpy(f), "label": torch.from_numpy(real_scan.label.astype(np.int64))}])
    return module


@pytest.fixture(scope="module")
def svm_onnx(tmp_path_factory, svm_module):
    module = svm_module
    path = tmp_path_factory.mktemp("svm") / "svm.onnx"
    export_onnx(module, module.example_input_array, path, *module.onnx_io_names(), metadata=module.onnx_metadata())
    return path


def test_svm_segments_a_real_scan(svm_onnx, real_scan):
    seg = RoadSegmenter(svm_onnx)
    out = seg(real_scan.xyz, real_scan.intensity, real_scan.ring, real_scan.returned)
    assert out.ok and out.road.shape == (len(real_scan),)
    assert Counts().add(out.road, real_scan.label, real_scan.returned).metrics()["f1"] > 0.6
    # raw KITTI points with no ring: recovered inside, same answer on the real points
    n = int(real_scan.returned.sum())
    raw = seg(real_scan.xyz[:n], real_scan.intensity[:n])
    assert raw.ok and np.mean(raw.road == out.road[:n]) > 0.99


@pytest.mark.parametrize("case, reason", [
    ("empty", "empty scan"), ("shape", "expected (N, 3)"), ("lengths", "different lengths"), ("all_nan", "no returned"),
])
def test_bad_scans_give_an_empty_result_with_a_reason(svm_onnx, case, reason):
    seg = RoadSegmenter(svm_onnx)
    xyz, inten = np.ones((100, 3), np.float32), np.ones(100, np.float32)
    args = {"empty": (np.zeros((0, 3)), np.zeros(0)), "shape": (np.ones((100, 2)), inten),
            "lengths": (xyz, inten[:50]), "all_nan": (np.full((100, 3), np.nan), inten)}[case]
    out = seg(*args)
    assert not out.ok and reason in out.reason and len(out.road) == 0


def test_nan_points_become_non_returns(svm_onnx, real_scan):
    n = int(real_scan.returned.sum())
    xyz = real_scan.xyz[:n].copy()
    xyz[::100] = np.nan
    out = RoadSegmenter(svm_onnx)(xyz, real_scan.intensity[:n])
    assert out.ok and "non-finite points treated as non-returns" in out.reason and len(out.road) == n


def test_segmenter_checks_metadata(svm_onnx):
    with pytest.raises(ModelMetadataError, match="n_lasers"):
        RoadSegmenter(svm_onnx, n_lasers=32)


def test_pointnet_onnx_in_the_runtime(tmp_path, real_scan):
    module = RoadNetModule(arch="pointnet", net={"local_widths": [8], "global_widths": [16], "head_widths": [8]})
    path = tmp_path / "pn.onnx"
    export_onnx(module.net, module.example_input_array, path, *module.onnx_io_names(), metadata=module.onnx_metadata())
    out = RoadSegmenter(path)(real_scan.xyz, real_scan.intensity, real_scan.ring, real_scan.returned)
    assert out.ok and out.scores.shape == (len(real_scan),)


def test_skl2onnx_svm_gives_the_same_labels(svm_module, svm_onnx, real_scan, tmp_path):
    from src.learning.road_segmentation.svm import export_skl2onnx

    path = tmp_path / "svm_skl.onnx"
    meta = svm_module.onnx_metadata()
    export_skl2onnx(svm_module.net, str(path), {k: meta[k] for k in ("model", "n_lasers", "window", "threshold")})
    args = (real_scan.xyz, real_scan.intensity, real_scan.ring, real_scan.returned)
    a, b = RoadSegmenter(svm_onnx)(*args), RoadSegmenter(path)(*args)
    assert a.ok and b.ok and np.mean(a.road == b.road) > 0.999
