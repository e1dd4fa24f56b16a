"""Road segmentation on the car: raw lidar scan -> road / not road per point (thesis 3.3.2).

``RoadSegmenter`` loads an exported ONNX model (the linear SVM or PointNet; the metadata says
which and with what feature window) and labels a raw scan: x, y, z, intensity and, when the
driver gives them, the laser ring and non-return flag (both are recovered from the point angles
otherwise, ``src.data.lidar.range_image``). Features come from ``road_features``, the code used in training.
It never raises inside the control loop: an empty scan, mismatched arrays or a failing session
give an empty ``RoadSegmentation`` with ``ok=False`` and the reason; non-finite points (some
drivers emit NaN for non-returns) are treated as non-returns and reported. Numpy + onnxruntime.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from src.runtime.onnx_model import OnnxModel
from src.runtime.maplite.perception.road_features import expand_one_hot, road_features
from src.data.lidar.range_image import recover_rings

SUPPORTED = ("svm", "pointnet")


@dataclass
class RoadSegmentation:
    road: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))      # (N,) road per point
    scores: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.float32))  # (N,) > 0 = road
    ok: bool = False
    reason: str = ""
    runtime_s: float = 0.0


class RoadSegmenter:
    """Load ``model_path`` (maplite ONNX, metadata ``model`` in SUPPORTED) once; call per scan."""

    def __init__(self, model_path, n_lasers: int = 64, n_columns: int = 2048, threads: int = 1):
        self.model = OnnxModel(model_path, expected={"n_lasers": n_lasers}, threads=threads)
        self.kind = self.model.metadata.get("model")
        if self.kind not in SUPPORTED:
            raise ValueError(f"{model_path}: metadata model={self.kind!r}; the runtime segmenter runs {SUPPORTED}")
        self.window = tuple(self.model.metadata.get("window", (1, 9)))
        self.expanded = self.model.metadata.get("input") == "expanded"   # the skl2onnx form of the SVM
        self.threshold = float(self.model.metadata.get("threshold", 0.0))
        self.n_lasers, self.n_columns = n_lasers, n_columns

    def __call__(self, xyz, intensity, ring=None, returned=None) -> RoadSegmentation:
        start = time.perf_counter()
        try:
            xyz = np.asarray(xyz, dtype=np.float32)
            intensity = np.asarray(intensity, dtype=np.float32).reshape(-1)
            if xyz.ndim != 2 or xyz.shape[1] != 3:
                return RoadSegmentation(reason=f"xyz has shape {xyz.shape}, expected (N, 3)")
            n = len(xyz)
            if n == 0:
                return RoadSegmentation(reason="empty scan")
            if len(intensity) != n or (ring is not None and len(ring) != n) or (returned is not None and len(returned) != n):
                return RoadSegmentation(reason=f"arrays of different lengths for a scan of {n} points")
            returned = np.ones(n, dtype=bool) if returned is None else np.asarray(returned, dtype=bool).copy()
            finite = np.isfinite(xyz.sum(axis=1) + intensity)  # any NaN/inf component makes the sum non-finite
            note = ""
            if not finite.all():
                note = f"{int((~finite).sum())} non-finite points treated as non-returns"
                returned &= finite
                xyz = np.where(finite[:, None], xyz, 0.0).astype(np.float32)
                intensity = np.where(finite, intensity, 0.0).astype(np.float32)
            if not returned.any():
                return RoadSegmentation(reason="no returned points in the scan" + (f" ({note})" if note else ""))
            if ring is None:
                ring = np.zeros(n, dtype=np.int16)
                ring[returned] = recover_rings(xyz[returned], self.n_lasers)
            ring = np.clip(np.asarray(ring), 0, self.n_lasers - 1).astype(np.int16)
            feats = road_features(xyz, intensity, ring, returned, self.n_lasers, self.n_columns, self.window)
            if self.kind == "pointnet":
                feats = np.concatenate([xyz, feats[:, 2:4]], axis=1)
            elif self.expanded:
                feats = expand_one_hot(feats, self.n_lasers)
            scores = self.model(feats)[-1].reshape(-1)  # skl2onnx: (label, scores); torch: (scores,)
            return RoadSegmentation(scores > self.threshold, scores, True, note, time.perf_counter() - start)
        except Exception as exc:  # noqa: BLE001 - the control loop gets a reason, never an exception
            return RoadSegmentation(reason=f"segmentation failed: {type(exc).__name__}: {exc}",
                                    runtime_s=time.perf_counter() - start)
