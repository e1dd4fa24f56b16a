"""The car-side MapLite 2.0 pipeline: sensor frames -> HD map (thesis 4.3, Fig. 4-2).

Per lidar scan, ``add_scan`` paints it (camera images, or colours given) and stores it in the BEV
accumulator (src.runtime.maplite2.bev.projection). Per frame, ``step(pose, t)`` runs the stages of Fig. 4-2:

  projection   the scans of the last ``accumulate_s`` seconds gridded in the vehicle frame at ``pose``
               (multi-resolution BEV: intensity, height, colour);
  sdt          the SDT input channel: distance from each cell to the SD map's centrelines at ``pose``
               (``src.runtime.maplite2.bev.sdt.sd_distance_channel``, the function the BEV world renders its
               training frames with);
  segmenter    the ONNX BEV segmenter (src.runtime.maplite2.segmentation.segmenter) -> labels and the valid mask; or,
               for the Oracle row, labels given to ``step`` (``labels=``) or by an ``oracle`` hook;
  dts          the occlusion-aware class distance transforms of road, intersection and lane line
               (src.runtime.maplite2.distance_transforms, clipped at the estimator's delta_max);
  estimator    the belief update of the HD map model (src.runtime.maplite2.hdmap.estimator) from the
               MapLite prior of the SD map (src.runtime.maplite2.hdmap.prior).

The pose (x, y, yaw) of the vehicle in the SD map frame is an input: localisation is separate
(thesis 4.4 uses the SLAM-style ground-truth pose). The BEV grid must be centred on the vehicle
(the estimator's grid convention, src.maps.hd_raster).

``step`` never raises: each fault gives a defined ``PipelineResult.status`` and keeps the map:
  "updated"           the estimator moved the in-view parameters;
  "estimate_kept"     the estimator refused the frame (no parameter in view, a diverging or
                      non-finite optimisation): previous estimate kept, ``report.message`` says why;
  "no_data"           the frame has no valid pixel (no scans in the window, or every label ignored);
  "segmenter_failed"  the segmenter returned no result or raised; map unchanged;
  "no_labels"         neither a segmenter, an oracle nor ``labels=``;
  "bad_input"         a bad pose or labels array; "error": any other exception in a stage.
The prior's warnings (an SD edge without lane counts -> the prior's default, an intersection of a
degree never seen in training) are in every result's ``warnings``, with the frame's own (dropped scans).

numpy, scipy, OpenCV and onnxruntime; no torch.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from src.data.bev.frames import CHANNELS, IGNORE_INDEX
from src.maps.sd_map import SDMap
from src.runtime.maplite2.hdmap.estimator import (
    CLASSES as DT_CLASSES,
)
from src.runtime.maplite2.hdmap.estimator import (
    HDMapEstimator,
    HDMapEstimatorParams,
    UpdateReport,
    load_estimator_params,
)
from src.runtime.maplite2.hdmap.model import HDMapModel
from src.runtime.maplite2.hdmap.prior import MapLitePrior
from src.runtime.maplite2.hdmap.render import RenderedMap, render
from src.runtime.maplite2.distance_transforms import class_distance_transforms
from src.runtime.maplite2.bev.grid import BevGridSpec, pose_matrix
from src.runtime.maplite2.bev.projection import BevAccumulator
from src.runtime.maplite2.bev.sdt import sd_distance_channel
from src.utils.config import ConfigError, from_mapping

STAGES = ("projection", "sdt", "segmenter", "dts", "estimator")
STATUSES = ("updated", "estimate_kept", "no_data", "segmenter_failed", "no_labels", "bad_input", "error")
DT_CLASS_IDS = (1, 2, 3)     # road, intersection, lane line in src.data.bev.frames.CLASSES (thesis Table 4.1)
N_CLASSES = 4




# ---- parameters ---------------------------------------------------------------------------------
CONFIG = "configs/maplite2/pipeline.yaml"


@dataclass
class PipelineParams:
    """configs/maplite2/pipeline.yaml documents each field (and holds these defaults)."""

    grid_m: float = 51.2                    # ours (as the BEV world): 256 x 256 cells at 0.2 m
    resolutions: tuple = (0.2, 0.4, 0.8)    # thesis 4.3.2 "several resolutions"
    accumulate_s: float = 4.0               # thesis 4.3.2 / 4.4.1: four seconds of scans per frame
    max_scans: int = 40                     # thesis 4.4.1: 4 s at 10 Hz
    sdt_clip_m: float = 20.0                # the BEV world's SDT clip (src.sim.bev.world.FrameParams)
    estimator: HDMapEstimatorParams = field(default_factory=HDMapEstimatorParams)

    def __post_init__(self):
        for name in ("grid_m", "accumulate_s", "sdt_clip_m"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
                raise ValueError(f"{name}={v!r}; expected a number > 0")
            setattr(self, name, float(v))
        if not (isinstance(self.max_scans, int) and self.max_scans >= 1):
            raise ValueError(f"max_scans={self.max_scans!r}; expected an integer >= 1")
        self.resolutions = tuple(float(r) for r in self.resolutions)
        self.spec()   # BevGridSpec names a bad extent / resolution

    def spec(self) -> BevGridSpec:
        return BevGridSpec.square(self.grid_m, self.resolutions)


def load_pipeline_params(cfg: dict | PipelineParams | None = None, root: str | Path = ".") -> PipelineParams:
    """PipelineParams from a mapping (configs/maplite2/pipeline.yaml): its fields, ``estimator_config``
    (a path, relative to ``root``, of configs/estimator/hdmap.yaml) and ``estimator`` overrides.
    Unknown keys and bad values raise ConfigError (a ValueError) naming the file and the key."""
    if isinstance(cfg, PipelineParams):
        return cfg
    items = dict(cfg or {})
    est_cfg = {}
    path = items.pop("estimator_config", None)
    if path:
        import yaml

        p = Path(root) / path
        if not p.is_file():
            raise ConfigError(f"{CONFIG}: estimator_config {p} is not a file; expected the "
                              "estimator YAML (configs/estimator/hdmap.yaml)")
        est_cfg = yaml.safe_load(p.read_text()) or {}
    est_cfg.update(dict(items.pop("estimator", None) or {}))
    items["estimator"] = load_estimator_params(est_cfg or None)
    return from_mapping(PipelineParams, items, CONFIG)


# ---- results ------------------------------------------------------------------------------------
@dataclass
class PipelineResult:
    status: str                                # one of STATUSES (module doc)
    message: str
    t: float
    pose: tuple
    report: UpdateReport | None                # the estimator's report; None when it did not run
    mean: np.ndarray                           # the HD map's parameter mean / variance after this frame
    var: np.ndarray
    structure: HDMapModel = field(repr=False)  # the model whose values mean / var are
    timings_s: dict = field(default_factory=dict)    # wall seconds per stage that ran, and "total"
    cpu_s: dict = field(default_factory=dict)        # process CPU seconds per stage, and "total"
    warnings: list = field(default_factory=list)
    n_scans: int = 0                           # scans gridded
    valid_fraction: float = 0.0                # cells whose labels the distance transforms used
    frame: dict | None = field(default=None, repr=False)   # keep_frames: bev, labels, valid, dts

    @property
    def ok(self) -> bool:
        return self.status == "updated"

    @property
    def model(self) -> HDMapModel:
        """The current HD map model (a copy with this frame's values)."""
        return self.structure.copy_values(self.mean, self.var)

    def render(self, frame=None) -> RenderedMap:
        """Road, intersection polygons and lane lines of the current map, in ``frame`` (None = map frame)."""
        return render(self.structure, self.mean, frame=frame)


# ---- the pipeline -------------------------------------------------------------------------------
class MapLite2Pipeline:
    """SD map + MapLite prior (+ ONNX segmenter) -> online HD map estimate (module doc).

    ``segmenter``: a ``BevSegmenter`` (or any callable (6, H, W) -> BevSegmentation), or None when the
    labels come from ``labels=`` / ``oracle(pose, spec) -> (H, W) labels`` (the Oracle row)."""

    def __init__(self, sd_map: SDMap, prior: MapLitePrior | HDMapModel, segmenter=None,
                 params: PipelineParams | dict | None = None,
                 oracle: Callable[[tuple, BevGridSpec], np.ndarray] | None = None, keep_frames: bool = False):
        if not isinstance(sd_map, SDMap):
            raise TypeError(f"sd_map: {type(sd_map).__name__}; expected an SDMap")
        self.params = load_pipeline_params(params)
        self.spec = self.params.spec()
        self.sd = sd_map
        if isinstance(prior, MapLitePrior):
            model, self.prior_warnings = prior.model_for(sd_map)
        elif isinstance(prior, HDMapModel):       # e.g. a saved posterior as the next traversal's prior
            model, self.prior_warnings = prior, []
        else:
            raise TypeError(f"prior: {type(prior).__name__}; expected a MapLitePrior or an HDMapModel")
        self.estimator = HDMapEstimator(model, self.params.estimator)
        self.segmenter, self.oracle, self.keep_frames = segmenter, oracle, keep_frames
        self.accumulator = BevAccumulator(self.spec, n_scans=self.params.max_scans)
        self._scan_t: deque[float] = deque(maxlen=self.params.max_scans)
        self._pending: list[str] = []             # scan warnings for the next result

    @property
    def model(self) -> HDMapModel:
        return self.estimator.model

    def reset(self) -> None:
        """Forget the stored scans (the map estimate is kept)."""
        self.accumulator.clear()
        self._scan_t.clear()

    # ---- per scan ----------------------------------------------------------------------------
    def add_scan(self, points, intensity, pose, t: float, images=None, rgb=None) -> bool:
        """Store one lidar scan: ``points`` (N, 3) and ``intensity`` (N,) in the vehicle frame at ``pose``
        ((x, y, yaw) in the SD map frame or a 4x4 T_map_vehicle), time ``t`` (s); painted from ``images``
        [(RGB uint8 image, CameraModel)] or ``rgb`` (N, 3). A bad scan is dropped (False), and the next
        result says why; time running backwards starts a new window."""
        try:
            t = float(t)
            if not np.isfinite(t):
                raise ValueError(f"t={t!r}: expected a finite time in seconds")
            if self._scan_t and t < self._scan_t[-1]:
                self._pending.append(f"scan at t={t:.3f} s is older than the last one ({self._scan_t[-1]:.3f} s): "
                                     "the scan window restarts")
                self.reset()
            self.accumulator.add(points, intensity, pose_matrix(pose, "add_scan pose"), images=images, rgb=rgb)
            self._scan_t.append(t)
            return True
        except Exception as err:  # noqa: BLE001 - a bad scan must not stop the car's loop
            self._pending.append(f"scan at t={t} dropped: {type(err).__name__}: {err}")
            return False

    def _drop_old(self, t: float) -> None:
        """Keep the scans of (t - accumulate_s, t]; none left -> an empty accumulator."""
        acc = self.accumulator
        while self._scan_t and self._scan_t[0] <= t - self.params.accumulate_s + 1e-9:
            self._scan_t.popleft()
            acc.scans.popleft()
        if not self._scan_t:
            acc.clear()

    # ---- per frame ---------------------------------------------------------------------------
    def step(self, pose, t: float, labels=None) -> PipelineResult:
        """One frame at ``pose`` = (x, y, yaw) (SD map frame) and time ``t``; ``labels`` (H, W) class ids
        (255 = ignore) replace the segmenter (the Oracle row). Never raises (module doc)."""
        wall0, cpu0 = time.perf_counter(), time.process_time()
        timings, cpu = {}, {}
        warnings = list(self.prior_warnings) + self._pending
        self._pending = []
        state = {"frame": None, "n_scans": 0, "valid_fraction": 0.0, "report": None}

        def result(status: str, message: str) -> PipelineResult:
            timings["total"] = time.perf_counter() - wall0
            cpu["total"] = time.process_time() - cpu0
            m = self.estimator.model
            p = tuple(float(v) for v in np.ravel(pose)) if _finite_pose(pose) else ()
            return PipelineResult(status, message, float(t) if _is_number(t) else float("nan"), p, state["report"],
                                  m.mean, m.var, m, timings, cpu, warnings, state["n_scans"],
                                  state["valid_fraction"], state["frame"])

        def no_data(reason: str) -> PipelineResult:
            state["report"] = UpdateReport(False, 0, f"frame has no valid pixels ({reason}); estimate unchanged")
            return result("no_data", state["report"].message)

        def timed(stage: str, fn):
            w, c = time.perf_counter(), time.process_time()
            try:
                return fn()
            finally:
                timings[stage] = time.perf_counter() - w
                cpu[stage] = time.process_time() - c

        if not _finite_pose(pose):
            return result("bad_input", f"pose {pose!r}: expected finite (x, y, yaw) in the SD map frame; map unchanged")
        if not _is_number(t):
            return result("bad_input", f"t={t!r}: expected a finite time in seconds; map unchanged")
        pose = np.asarray(pose, float).ravel()
        stage = "projection"
        try:
            self._drop_old(float(t))
            state["n_scans"] = len(self.accumulator)
            bev = timed(stage, lambda: self._bev(pose))
            stage = "sdt"
            bev[5] = timed(stage, lambda: sd_distance_channel(self.sd, pose, self.spec, self.params.sdt_clip_m))
            has_data = ~(np.isnan(bev[0]) & np.isnan(bev[1]))
            frame = {"bev": bev} if self.keep_frames else None
            state["frame"] = frame
            if not has_data.any():
                reason = (f"no scans in the last {self.params.accumulate_s:.1f} s" if not state["n_scans"]
                          else "no lidar point in the grid")
                return no_data(reason)

            stage = "segmenter"
            lab, valid, why = timed(stage, lambda: self._labels(bev, pose, labels, has_data))
            if why:
                return result(*why)
            if frame is not None:
                frame.update(labels=lab, valid=valid)
            state["valid_fraction"] = float(valid.mean())
            if not valid.any():
                return no_data("no cell has both sensor data and a label")

            stage = "dts"
            res = self.spec.resolution
            d = timed(stage, lambda: class_distance_transforms(
                lab, valid, N_CLASSES, res, self.params.estimator.delta_max, classes=DT_CLASS_IDS))
            dts = dict(zip(DT_CLASSES, d))
            if frame is not None:
                frame["dts"] = dts

            stage = "estimator"
            rep = timed(stage, lambda: self.estimator.update(dts, res, pose))
            state["report"] = rep
            return result("updated" if rep.ok else "estimate_kept", rep.message)
        except _BadLabels as err:
            return result("bad_input", f"{err}; map unchanged")
        except Exception as err:  # noqa: BLE001 - the contract: nothing raises out of step
            return result("error", f"{stage} failed: {type(err).__name__}: {err}; map unchanged")

    def _bev(self, pose: np.ndarray) -> np.ndarray:
        """(6, H, W) float32 in src.data.bev.frames.CHANNELS order; the SDT channel is filled by ``step``."""
        f = self.accumulator.project(pose_matrix(pose, "step pose"))
        bev = np.empty((len(CHANNELS),) + self.spec.shape, np.float32)
        bev[0:2] = f.channels[0:2]
        np.multiply(f.channels[2:5], np.float32(1 / 255.0), out=bev[2:5])    # colours as the dataset: 0..1
        return bev

    def _labels(self, bev, pose, labels, has_data):
        """(labels, valid, None) or (None, None, (status, message))."""
        shape = self.spec.shape
        if labels is None and self.segmenter is None and self.oracle is not None:
            labels = self.oracle(tuple(pose), self.spec)
        if labels is not None:
            lab = np.asarray(labels)
            if lab.shape != shape or not np.issubdtype(lab.dtype, np.integer):
                raise _BadLabels(f"labels: shape {lab.shape} dtype {lab.dtype}; expected integer class ids {shape}")
            valid = has_data & (lab != IGNORE_INDEX)
            bad = valid & ((lab < 0) | (lab >= N_CLASSES))
            if bad.any():
                raise _BadLabels(f"labels: values {np.unique(lab[bad])[:5].tolist()} at valid cells; expected "
                                 f"0..{N_CLASSES - 1} or {IGNORE_INDEX}")
            return lab, valid, None
        if self.segmenter is None:
            return None, None, ("no_labels", "no segmenter, no oracle and no labels for this frame; map unchanged")
        try:
            seg = self.segmenter(bev)
        except Exception as err:  # noqa: BLE001 - BevSegmenter never raises; another callable might
            return None, None, ("segmenter_failed", f"segmenter raised {type(err).__name__}: {err}; map unchanged")
        if not getattr(seg, "ok", False):
            seen = np.asarray(getattr(seg, "valid", np.zeros((0, 0), bool)))
            if seen.shape == shape and not seen.any():      # the segmenter found no sensor data: "no_data"
                return np.zeros(shape, np.uint8), seen.astype(bool), None
            return None, None, ("segmenter_failed", f"segmenter: {getattr(seg, 'reason', '?')}; map unchanged")
        lab = np.asarray(seg.labels)
        if lab.shape != shape:
            return None, None, ("segmenter_failed", f"segmenter labels {lab.shape}, expected {shape}; map unchanged")
        return lab, has_data & np.asarray(seg.valid, bool) & (lab != IGNORE_INDEX), None


class _BadLabels(ValueError):
    pass


def _is_number(v) -> bool:
    try:
        return bool(np.isfinite(float(v)))
    except (TypeError, ValueError):
        return False


def _finite_pose(pose) -> bool:
    try:
        p = np.asarray(pose, dtype=float).ravel()
    except (TypeError, ValueError):
        return False
    return p.shape == (3,) and bool(np.all(np.isfinite(p)))
