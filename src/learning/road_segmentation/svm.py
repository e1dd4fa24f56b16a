"""The linear SVM road classifier of thesis 3.3.2: scikit-learn LinearSVC on the five features, as a torch module.

Features (``src.runtime.maplite.perception.road_features``): z, local variance, intensity, non-return flag, laser id.
The laser id enters as a one-hot term (one bias per laser: the "systemic bias between the
transmitters", 3.3.2), the variance as ``log(v + eps)`` (its spread spans decades) and the dense
features standardised. ``fit_linear_svm`` trains a class-balanced LinearSVC on that expansion and
``LinearRoadSVM`` holds the result as buffers: ``forward(features (N, 5)) -> scores (N,)`` with
score > 0 = road, the SVM's decision function. Its ONNX graph is a few elementwise ops and a Gather.
``to_sklearn`` / ``export_skl2onnx`` give the same model as a scikit-learn LinearSVC (on the
one-hot expansion) through skl2onnx.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from src.runtime.maplite.perception.road_features import N_DENSE, VARIANCE_EPS, expand_one_hot


def expand(features: np.ndarray, n_lasers: int = 64) -> np.ndarray:
    """(N, 5) features -> (N, 4 + n_lasers): [z, log variance, intensity, non_return, one-hot laser]."""
    return expand_one_hot(features, n_lasers).astype(np.float64)


@dataclass
class SvmFit:
    mean: np.ndarray        # (4,)
    std: np.ndarray         # (4,)
    weight: np.ndarray      # (4,) on standardised dense features
    laser_bias: np.ndarray  # (n_lasers,) intercept included
    n_samples: int


def fit_linear_svm(features: np.ndarray, labels: np.ndarray, c: float = 0.1, max_samples: int = 400_000,
                   n_lasers: int = 64, seed: int = 0) -> SvmFit:
    """Class-balanced LinearSVC (squared hinge, L2) on labelled points (labels 0/1)."""
    from sklearn.svm import LinearSVC

    keep = labels >= 0
    features, labels = features[keep], labels[keep]
    if len(np.unique(labels)) < 2:
        raise ValueError("fit_linear_svm: training points hold only one class; need road and not-road")
    if len(labels) > max_samples:
        idx = np.random.default_rng(seed).choice(len(labels), max_samples, replace=False)
        features, labels = features[idx], labels[idx]
    x = expand(features, n_lasers)
    mean, std = x[:, :N_DENSE].mean(0), x[:, :N_DENSE].std(0)
    std[std < 1e-9] = 1.0
    x[:, :N_DENSE] = (x[:, :N_DENSE] - mean) / std
    svm = LinearSVC(C=c, class_weight="balanced", dual=False, max_iter=2000, random_state=seed).fit(x, labels)
    coef = svm.coef_[0]
    return SvmFit(mean, std, coef[:N_DENSE], coef[N_DENSE:] + svm.intercept_[0], len(labels))


class LinearRoadSVM(nn.Module):
    """The fitted SVM as a torch module: (N, 5) features -> (N,) decision values."""

    def __init__(self, n_lasers: int = 64):
        super().__init__()
        self.n_lasers = n_lasers
        self.register_buffer("mean", torch.zeros(N_DENSE))
        self.register_buffer("std", torch.ones(N_DENSE))
        self.register_buffer("weight", torch.zeros(N_DENSE))
        self.register_buffer("laser_bias", torch.zeros(n_lasers))

    def load_fit(self, fit: SvmFit) -> None:
        for name in ("mean", "std", "weight", "laser_bias"):
            getattr(self, name).copy_(torch.as_tensor(getattr(fit, name), dtype=torch.float32))

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        # standardisation folded into the weights and written per column: onnxruntime runs these
        # elementwise ops ~10x faster than slice/concat + a (N, 4) x (4,) MatMul on 130k points
        w = self.weight / self.std
        bias = self.laser_bias - (self.weight * self.mean / self.std).sum()
        log_var = torch.log(features[:, 1].clamp_min(0) + VARIANCE_EPS)
        laser = features[:, N_DENSE].long().clamp(0, self.n_lasers - 1)
        return (features[:, 0] * w[0] + log_var * w[1] + features[:, 2] * w[2] + features[:, 3] * w[3]
                + bias[laser])

    def to_sklearn(self):
        """The same decision function as a scikit-learn LinearSVC on ``expand``-ed features (scaling folded in)."""
        from sklearn.svm import LinearSVC

        w = (self.weight / self.std).double().numpy()
        b = (self.laser_bias.double() - (self.weight * self.mean / self.std).sum().double()).numpy()
        svm = LinearSVC()
        svm.coef_ = np.concatenate([w, b])[None]
        svm.intercept_, svm.classes_, svm.n_features_in_ = np.zeros(1), np.array([0, 1]), N_DENSE + self.n_lasers
        return svm


def export_skl2onnx(model: LinearRoadSVM, path: str, metadata: dict | None = None) -> str:
    """Write the SVM as a skl2onnx graph on the expanded (N, 4 + n_lasers) features, with maplite metadata."""
    import json

    from skl2onnx import convert_sklearn
    from skl2onnx.common.data_types import FloatTensorType

    from src.runtime.onnx_model import METADATA_PREFIX, code_version

    proto = convert_sklearn(model.to_sklearn(), initial_types=[("features", FloatTensorType([None, N_DENSE + model.n_lasers]))],
                            target_opset={"": 17, "ai.onnx.ml": 3})
    meta = {"code_version": code_version(), **(metadata or {}), "input": "expanded", "input_shape": [None, N_DENSE + model.n_lasers]}
    for key, value in meta.items():
        entry = proto.metadata_props.add()
        entry.key, entry.value = METADATA_PREFIX + key, json.dumps(value)
    from src.utils.atomic import atomic_write_bytes

    atomic_write_bytes(path, proto.SerializeToString())  # the runtime never loads half a model
    return path
