"""Road classifiers: the SVM equals scikit-learn in torch, ONNX (torch exporter and skl2onnx); PointNet and the
sparse U-Net run forward/backward; PointNet exports with a dynamic point count (thesis 3.3.2, 3.4.2)."""

import numpy as np
import onnxruntime as ort
import pytest
import torch

from src.learning.road_segmentation.svm import LinearRoadSVM, expand, export_skl2onnx, fit_linear_svm


def _toy_features(n=3000, seed=0):
    rng = np.random.default_rng(seed)
    label = (rng.random(n) < 0.3).astype(np.int8)
    f = np.zeros((n, 5), np.float32)
    f[:, 0] = -1.7 + 0.05 * rng.standard_normal(n) + 0.2 * (1 - label)
    f[:, 1] = np.where(label == 1, 1e-3, 3e-2) * rng.lognormal(0, 0.5, n)
    f[:, 2] = np.where(label == 1, 0.15, 0.35) + 0.05 * rng.standard_normal(n)
    f[:, 4] = rng.integers(0, 64, n)
    return f, label


@pytest.fixture(scope="module")
def svm():
    f, y = _toy_features()
    model = LinearRoadSVM()
    model.load_fit(fit_linear_svm(f, y, max_samples=2000))
    return model


def test_svm_separates_and_equals_sklearn(svm):
    f, y = _toy_features(seed=1)
    with torch.no_grad():
        scores = svm(torch.from_numpy(f)).numpy()
    assert np.mean((scores > 0) == (y == 1)) > 0.95
    assert np.allclose(svm.to_sklearn().decision_function(expand(f)), scores, atol=1e-4)


def test_svm_needs_both_classes():
    f, _ = _toy_features(100)
    with pytest.raises(ValueError, match="one class"):
        fit_linear_svm(f, np.zeros(100, np.int8))


def test_svm_onnx_exports_agree(svm, tmp_path):
    from src.learning.onnx_export import export_onnx
    from src.learning.road_segmentation.module import RoadSVMModule

    module = RoadSVMModule()
    module.net.load_state_dict(svm.state_dict())
    report = export_onnx(module, module.example_input_array, tmp_path / "svm.onnx", ["features"], ["scores"],
                         metadata=module.onnx_metadata())
    assert report.max_abs_diff < 1e-4
    f, _ = _toy_features(50, seed=2)
    with torch.no_grad():
        ref = svm(torch.from_numpy(f)).numpy()
    torch_onnx = ort.InferenceSession(str(tmp_path / "svm.onnx")).run(None, {"features": f})[0]
    export_skl2onnx(svm, str(tmp_path / "svm_skl.onnx"), {"model": "svm", "n_lasers": 64})
    skl = ort.InferenceSession(str(tmp_path / "svm_skl.onnx")).run(None, {"features": expand(f).astype(np.float32)})[-1]
    assert np.allclose(torch_onnx, ref, atol=1e-4) and np.allclose(skl.reshape(-1), ref, atol=1e-4)


def test_pointnet_exports_with_dynamic_point_count(tmp_path):
    from src.learning.onnx_export import export_onnx
    from src.learning.road_segmentation.module import RoadNetModule

    module = RoadNetModule(arch="pointnet", net={"local_widths": [16, 16], "global_widths": [32], "head_widths": [16]})
    inputs, outputs = module.onnx_io_names()
    export_onnx(module.net, module.example_input_array, tmp_path / "pn.onnx", inputs, outputs,
                metadata=module.onnx_metadata(), check_batch_sizes=(1, 7, 500))
    x = np.random.default_rng(0).standard_normal((1234, 5)).astype(np.float32)
    (y,) = ort.InferenceSession(str(tmp_path / "pn.onnx")).run(None, {"points": x})
    assert y.shape == (1234,)


def test_pointnet_global_feature_sees_the_whole_scan():
    from src.learning.road_segmentation.pointnet import PointNetSeg

    net = PointNetSeg(local_widths=(8,), global_widths=(8,), head_widths=(8,)).eval()
    x = torch.randn(100, 5)
    with torch.no_grad():
        a = net(x)[:10]
        b = net(torch.cat([x[:10], 50 * torch.randn(90, 5)]))[:10]
    assert not torch.allclose(a, b)  # the same 10 points, other context -> other logits


def test_sparse_unet_forward_backward_on_cpu():
    from src.learning.road_segmentation.sparseconv_unet import SparseConvUNet

    torch.manual_seed(0)
    net = SparseConvUNet(widths=(4, 8), voxel_size=0.5, extent=(16.0, 16.0, 4.0))
    xyz = torch.rand(2000, 3) * torch.tensor([30.0, 30.0, 3.0]) - torch.tensor([15.0, 15.0, 2.0])
    xyz[0] = torch.tensor([100.0, 0.0, 0.0])  # outside the grid
    logits = net(xyz, torch.randn(2000, 4))
    assert logits.shape == (2000,) and logits[0] == -10.0
    logits.sum().backward()
    assert all(p.grad is not None for p in net.parameters() if p.requires_grad)


def test_sparse_unet_is_not_onnx_exportable(tmp_path):
    """spconv's convolutions are autograd Functions over C++ kernels that the ONNX tracer cannot record."""
    from src.learning.road_segmentation.sparseconv_unet import SparseConvUNet

    net = SparseConvUNet(widths=(4, 8), voxel_size=0.5, extent=(16.0, 16.0, 4.0)).eval()
    xyz = torch.rand(500, 3) * 10
    with pytest.raises(RuntimeError):
        torch.onnx.export(net, (xyz, torch.randn(500, 4)), str(tmp_path / "s.onnx"), dynamo=False)
