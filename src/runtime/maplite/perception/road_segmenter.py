"""Road segmentation on the car: raw lidar scan -> road / not road per point (thesis 3.3.2).

``RoadSegmenter`` loads an exported ONNX model (the linear SVM or PointNet; the metadata says
which and with what feature window) and labels a raw scan: x, y, z, intensity and, when the
driver gives them, the laser ring and non-return flag (both are recovered from the point angles
otherwise, ``src.data.lidar.range_image``). Features come from ``road_features``, the code used in training.
It never raises inside the control loop: an empty scan, mismatched arrays or a failing session
give an empty ``RoadSegmentation`` with ``ok=False`` and the reason; non-finite points (some
drivers emit NaN for non-returns) are treated as non-returns and reported. A model whose scores
are not finite (or not one per point) is a failed inference: ``ok=False``, never a scan labelled
"not road" (ARCHITECTURE.md "Errors and safety").

At load the graph and metadata are checked (``ModelMetadataError`` naming the file and field):
``model`` one of SUPPORTED; one float32 input [N, F] with a dynamic point axis and F the features
the runtime builds (5, or 4 + n_lasers for the expanded SVM, 5 for PointNet); a float score output
[N] or [N, 1] (the last output: skl2onnx puts a label first); ``window`` two integers >= 1 (the
range-image neighbourhood of ``road_features``); ``threshold`` a finite number. Numpy + onnxruntime.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from src.runtime.onnx_model import DYNAMIC, FLOAT, ModelMetadataError, OnnxModel, TensorSpec
from src.runtime.maplite.perception.road_features import N_DENSE, expand_one_hot, road_features
from src.data.lidar.range_image import recover_rings

SUPPORTED = ("svm", "pointnet")
N_FEATURES = 5  # road_features' columns; PointNet takes x, y, z, intensity, non_return (also 5)
MAX_WINDOW = 65  # ours: a range-image window beyond this is no local neighbourhood (the default is 1 x 9)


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
        m = self.model
        self.kind = m.metadata.get("model")
        if self.kind not in SUPPORTED:
            raise ModelMetadataError(f"{model_path}: metadata field 'model' is {self.kind!r}; the runtime "
                                     f"segmenter runs one of {SUPPORTED}")
        window = m.metadata_value("window", (1, 9))
        if (not isinstance(window, (list, tuple)) or len(window) != 2
                or not all(isinstance(w, int) and not isinstance(w, bool) and 1 <= w <= MAX_WINDOW for w in window)):
            raise ModelMetadataError(f"{model_path}: metadata field 'window' is {window!r}; expected two integers "
                                     f"in [1, {MAX_WINDOW}] (rows, columns of the range-image neighbourhood)")
        self.window = tuple(window)
        self.expanded = m.metadata.get("input") == "expanded"   # the skl2onnx form of the SVM
        self.threshold = m.metadata_number("threshold", 0.0)
        self.n_lasers, self.n_columns = n_lasers, n_columns
        n_in = N_DENSE + n_lasers if self.expanded else N_FEATURES
        m.check_inputs([TensorSpec(None, ((DYNAMIC, n_in),), use=f"{n_in} float32 features per point")])
        m.check_outputs([TensorSpec(None, ((DYNAMIC,), (DYNAMIC, 1)), (FLOAT, "tensor(double)"),
                                    "one road score per point", index=-1)])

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
            scores = np.asarray(self.model(feats)[-1]).reshape(-1)  # the score output (checked at load)
            if scores.shape != (n,):
                return RoadSegmentation(reason=f"model returned {scores.size} scores for {n} points (failed inference)",
                                        runtime_s=time.perf_counter() - start)
            bad = ~np.isfinite(scores)
            if bad.any():
                return RoadSegmentation(reason=f"model output not finite: {int(bad.sum())} of {n} scores NaN or inf "
                                               "(failed inference)", runtime_s=time.perf_counter() - start)
            return RoadSegmentation(scores > self.threshold, scores, True, note, time.perf_counter() - start)
        except Exception as exc:  # noqa: BLE001 - the control loop gets a reason, never an exception
            return RoadSegmentation(reason=f"segmentation failed: {type(exc).__name__}: {exc}",
                                    runtime_s=time.perf_counter() - start)
