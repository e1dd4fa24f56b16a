"""BEV semantic segmentation on the car: six-channel BEV frame -> per-cell class (thesis 4.3.2).

``BevSegmenter`` loads the exported DeepLabv3 (``src.learning.bev_segmentation.module``) and checks
its metadata at load: format, format version, channel order {I, Z, R, G, B, SDT} and classes
{background, road, intersection, lane_line} must match what the caller expects, else
``ModelMetadataError`` naming the field. Per frame it normalises with the training statistics in
the metadata (``normalise``, the code the datamodule trains with), replaces NaN by 0, runs the
model on windows of the size the graph accepts (one padded window when the frame is smaller,
overlapping windows averaged when larger; a dynamic-size graph takes the frame as it is) and
returns labels (H, W) uint8 with 255 where the frame had no sensor data (``no_data``) and the
class probabilities (4, H, W). Labels are the arg-max, or with ``class_log_bias`` the arg-max of
log p + bias (``src.runtime.maplite2.segmentation.decision``: an operating point for balanced per-class accuracy).
It never raises per frame: a wrong shape, an all-NaN frame, a failing session or a failed
inference (model output NaN / inf or of the wrong shape: never "everything background") give
``ok=False`` and the reason.

At load (ARCHITECTURE.md "Errors and safety") ``norm_mean`` must be 6 finite numbers and
``norm_std`` 6 finite numbers > 0, and the graph must take one float32 input [1 or N, 6, H, W]
(H, W fixed and >= 1, or dynamic) and give probabilities [1 or N, 4, H, W]; otherwise
``ModelMetadataError`` naming the file and the field or tensor. Numpy + onnxruntime only.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from src.data.bev.frames import CHANNELS, CLASSES, IGNORE_INDEX, VERSION
from src.runtime.maplite2.segmentation.decision import decide
from src.runtime.onnx_model import FLOAT, ModelMetadataError, OnnxModel, TensorSpec
from src.utils.config import ConfigError

ONNX_FORMAT = "maplite-bev-segmenter"
SENSOR_CHANNELS = [i for i, c in enumerate(CHANNELS) if c != "sdt"]


def no_data(bev: np.ndarray) -> np.ndarray:
    """(..., 6, H, W) -> (..., H, W): True where every sensor channel is NaN (the cell saw nothing)."""
    return np.isnan(bev[..., SENSOR_CHANNELS, :, :]).all(axis=-3)


def normalise(bev: np.ndarray, mean: np.ndarray, std: np.ndarray) -> np.ndarray:
    """(..., 6, H, W) -> float32 ``(x - mean) / std`` per channel, NaN and inf -> 0 (the channel mean)."""
    mean, std = np.asarray(mean, np.float32), np.asarray(std, np.float32)
    x = (np.asarray(bev, dtype=np.float32) - mean[:, None, None]) / std[:, None, None]
    return np.nan_to_num(x, nan=0.0, posinf=0.0, neginf=0.0).astype(np.float32, copy=False)


def window_starts(size: int, window: int) -> list[int]:
    """Starts of windows of length ``window`` covering ``size`` (overlapping evenly; [0] when it fits)."""
    if size <= window:
        return [0]
    n = math.ceil(size / window)
    return [round(i * (size - window) / (n - 1)) for i in range(n)]


@dataclass
class BevSegmentation:
    labels: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), dtype=np.uint8))   # (H, W), 255 = no data
    probabilities: np.ndarray = field(default_factory=lambda: np.zeros((len(CLASSES), 0, 0), np.float32))
    valid: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), dtype=bool))        # (H, W) cells with data
    ok: bool = False
    reason: str = ""
    runtime_s: float = 0.0


class BevSegmenter:
    """Load ``model_path`` once (metadata checked against ``channels``/``classes``/format); call per frame."""

    def __init__(self, model_path, channels=CHANNELS, classes=CLASSES, resolution_m: float | None = None,
                 threads: int = 1, class_log_bias=None):
        expected = {"format": ONNX_FORMAT, "format_version": VERSION, "channels": list(channels),
                    "classes": list(classes)}
        if resolution_m is not None:
            expected["resolution_m"] = float(resolution_m)
        self.n_channels, self.n_classes = len(channels), len(classes)
        self.model = m = OnnxModel(
            model_path, expected=expected, threads=threads,
            inputs=[TensorSpec(None, ((1, self.n_channels, None, None),), use="one normalised BEV frame, float32")],
            outputs=[TensorSpec(None, ((1, self.n_classes, None, None),), (FLOAT, "tensor(double)"),
                                "class probabilities per cell")])
        # float32 as the datamodule normalises; a std that is finite in float64 but 0 in float32 is refused too
        self.mean = m.metadata_array("norm_mean", self.n_channels).astype(np.float32)
        self.std = m.metadata_array("norm_std", self.n_channels, positive=True).astype(np.float32)
        if not (np.isfinite(self.mean).all() and (self.std > 0).all() and np.isfinite(1.0 / self.std).all()):
            raise ModelMetadataError(f"{model_path}: metadata fields 'norm_mean'/'norm_std' are {self.mean.tolist()}/"
                                     f"{self.std.tolist()}; expected float32-finite means and stds > 0")
        self.window = tuple(m.input_shape()[2:4])  # [batch, 6, H, W]; None for dynamic axes
        if any(w is not None and w < 1 for w in self.window):
            raise ModelMetadataError(f"{model_path}: graph input window {self.window}; expected H, W >= 1 or dynamic")
        self.resolution_m = m.metadata_number("resolution_m", 0.0)
        if self.resolution_m < 0:
            raise ModelMetadataError(f"{model_path}: metadata field 'resolution_m' is {self.resolution_m}; "
                                     "expected metres per cell > 0")
        try:
            bias = np.zeros(self.n_classes) if class_log_bias is None else np.asarray(class_log_bias, np.float64)
        except (TypeError, ValueError):
            bias = None
        if bias is None or bias.shape != (self.n_classes,) or not np.isfinite(bias).all():
            raise ConfigError(f"class_log_bias {class_log_bias!r}; expected {self.n_classes} finite numbers "
                              "(one log-prior shift per class, src.runtime.maplite2.segmentation.decision)")
        self.class_log_bias = bias

    def _run(self, x: np.ndarray) -> np.ndarray:
        """Normalised (6, H, W) -> probabilities (C, H, W), windowed to the graph's input size."""
        _, h, w = x.shape
        wh, ww = self.window[0] or h, self.window[1] or w
        prob = np.zeros((self.n_classes, h, w), np.float32)
        hits = np.zeros((h, w), np.float32)
        for r in window_starts(h, wh):
            for c in window_starts(w, ww):
                tile = x[:, r:r + wh, c:c + ww]
                th, tw = tile.shape[1:]
                if (th, tw) != (wh, ww):  # frame smaller than the window: pad with 0 (= the channel mean)
                    tile = np.pad(tile, ((0, 0), (0, wh - th), (0, ww - tw)))
                (out,) = self.model(tile[None])
                if out.shape[:2] != (1, self.n_classes) or out.shape[2] < th or out.shape[3] < tw:
                    raise _FailedInference(f"model output shape {out.shape} for a {tile.shape} window; expected "
                                           f"(1, {self.n_classes}, {wh}, {ww})")
                prob[:, r:r + th, c:c + tw] += out[0, :, :th, :tw]
                hits[r:r + th, c:c + tw] += 1
        return prob / hits

    def __call__(self, bev) -> BevSegmentation:
        start = time.perf_counter()
        try:
            bev = np.asarray(bev, dtype=np.float32)
            if bev.ndim != 3 or bev.shape[0] != self.n_channels or min(bev.shape[1:]) == 0:
                return BevSegmentation(reason=f"BEV frame has shape {bev.shape}, expected ({self.n_channels}, H, W)")
            empty = no_data(bev)
            if empty.all():
                return BevSegmentation(labels=np.full(bev.shape[1:], IGNORE_INDEX, np.uint8),
                                       valid=np.zeros(bev.shape[1:], bool), reason="no sensor data in the frame",
                                       runtime_s=time.perf_counter() - start)
            try:
                prob = self._run(normalise(bev, self.mean, self.std))
            except _FailedInference as exc:
                return BevSegmentation(reason=f"{exc} (failed inference)", runtime_s=time.perf_counter() - start)
            bad = ~np.isfinite(prob).all(axis=0)
            if bad.any():
                return BevSegmentation(reason=f"model output not finite in {int(bad.sum())} of {bad.size} cells "
                                              "(failed inference)", runtime_s=time.perf_counter() - start)
            labels = decide(prob, self.class_log_bias)
            labels[empty] = IGNORE_INDEX
            return BevSegmentation(labels, prob, ~empty, True, "", time.perf_counter() - start)
        except Exception as exc:  # noqa: BLE001 - the perception loop gets a reason, never an exception
            return BevSegmentation(reason=f"segmentation failed: {type(exc).__name__}: {exc}",
                                   runtime_s=time.perf_counter() - start)


class _FailedInference(RuntimeError):
    """The session ran but its output is not a probability map of the frame."""
