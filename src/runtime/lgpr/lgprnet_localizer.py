"""LGPRNet localizer on the car: ONNX model + LGPR map -> vehicle poses (thesis 5.6, 6.3.1).

``LGPRNetLocalizer`` loads an exported LGPRNet (``src.runtime.onnx_model.OnnxModel``), refusing a
file whose metadata (model, input shape, window size and length, label ranges, normalisation)
does not match its ``WindowGeometry``, and refuses a map shorter than one window. For a live
target frame and a coarse vehicle pose (GPS or the previous estimate, 5.6.1) it builds the
window of N_W map frames around the coarse pose, runs the network and decodes the
window-relative output into a world pose of the vehicle (rear axle), with the in-window
probability. Bad input (wrong frame shape, non-finite values, a coarse pose off the map or a
window past its end, a search region beyond ``max_search_m``), a low in-window probability and a
failed inference (non-finite or misshapen model output, an onnxruntime error) give a ``Fix``
with ``ok=False`` and the reason: "no fix", never a wrong pose and never an exception.

At load (ARCHITECTURE.md "Errors and safety") the graph itself is checked against how
``localize`` calls it, not only the metadata: one float32 input [N, N_F, 11, 369] whose batch
axis is dynamic (acquisition and phases run several windows as one batch) and whose frame count
is the geometry's N_F; outputs ``pose`` [N, 3] and ``in_window`` [N] (or [N, 1]), read by name so
that their order in the graph does not matter. A model that differs raises ``ModelMetadataError``
naming the file, the tensor and the expected form. Map frames and poses must be finite
(``MapTrack``: ``MapFormatError``).

Acquisition (``search_m`` > 0, used whenever the prior is the unit's GPS): one window covers
only +-length/2 along the track, less than the GPS error can be (``sensors.lgpr_gps_error_max_m``
2 m, 5.4.2), so windows are centred at the coarse pose and at steps of half a window length up
to ``search_m`` either side, run as one batch, and the one with the highest in-window
probability gives the fix (beyond the thesis: the use 5.6.2's future-work output is meant for).

Window phases (``phases`` > 1, ours): each window is also built with its frames moved along the
track by k / ``phases`` of the frame spacing (length / (N_W - 1), 0.44 m at the default), run in
the same batch, and the most probable window gives the fix. Why: the synthetic ground decorrelates
within a fraction of the 0.44 m frame spacing, so a target halfway between two window frames has
no frame that sees its ground; on held-out windows its lateral error is then 2-3x that of a
target on a frame (0.05-0.08 m against 0.02-0.03 m mean; longitudinal 0.16-0.23 m against
0.06-0.09 m). Finer lateral shifts in the network do not cure this (uniform windows: 0.031
against 0.032 m); a second window half a spacing over puts a frame within a quarter spacing of
every target, and the in-window probability, which rises with the best correlation, picks it
(held-out windows, tracking-sized prior errors: clear lateral mean 0.026 to 0.021 m, RMSE 0.039
to 0.026 m). Cost: one more window per phase in the batch (``experiments/bench_lgprnet.py``).

``localize_run`` runs it causally along a packed target run (each estimate uses only frames up
to its time, 6.3.1), on the tracker both LGPR localizers share (``src.runtime.lgpr.tracking``):
the prior is the tracker's prediction, searched over ``acquire_m`` when the frame before had no
fix; after ``lost_after_s`` without a fix, and at the start, it is the LGPR unit's own GPS
(``lgpr_utm_x, lgpr_utm_y, lgpr_yaw``), searched over ``acquire_m``. With ``gate_m`` (along,
lateral) a tracking fix farther than that from the prediction is "no fix" (an innovation gate:
the correlation localizer's tracking search cannot leave its +-0.25 m region either); a wrong
track then ends by ``lost_after_s`` and GPS re-acquisition. A fix found by a search outside that
gate starts a new track: the velocity forgets the old fixes (else one false fix, e.g. a target
before the map start, and the next right one make a velocity of metres per frame that leads the
prior away).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np

from src.maps.errors import MapFormatError
from src.runtime.lgpr.fusion import Odometry
from src.runtime.lgpr.tracking import NO_FIX, OK, Fix, Tracker, TrackerConfig
from src.runtime.lgpr.windows import (
    ARRAY_OFFSET_M,
    FRAME_SHAPE,
    MapTrack,
    WindowGeometry,
    array_to_vehicle,
    build_inputs,
    decode_poses,
    vehicle_to_array,
)
from src.runtime.onnx_model import DYNAMIC, FLOAT, OnnxModel, TensorSpec
from src.utils.config import ConfigError, from_mapping

MODEL_NAME = "lgprnet"
FORMAT_VERSION = 1
# ours: the pose head ends in a sigmoid (labels in [0, 1], 5.6.2); a label farther than this from 0.5
# is a broken model, not a pose (it would decode metres outside the window)
POSE_LABEL_LIMIT = 1.0


@dataclass(frozen=True)
class LGPRNetConfig:
    """The localizer's tunables: the thesis's one window at the coarse pose (5.6.1) by default;
    configs/benchmark/weather.yaml (``lgprnet_*``) sets ours."""

    min_probability: float = 0.5  # in-window probability below which the result is "no fix"
    max_offset_m: float = 2.0  # coarse poses farther than this from the map track are "no fix"
    phases: int = 1  # windows per coarse window, moved by k / phases of the frame spacing (module docstring)
    threads: int = 1  # ONNX Runtime intra-op threads
    # ours: the widest acquisition search a call may ask for (+-, along the track); the GPS error
    # bound is 2 m (sensors.lgpr_gps_error_max_m). A wider search_m is "no fix" before any allocation
    # (1e9 m would be 10^9 windows).
    max_search_m: float = 20.0

    def __post_init__(self):
        if int(self.phases) != self.phases or self.phases < 1:
            raise ValueError(f"phases: {self.phases!r}, expected an integer >= 1")
        for name in ("min_probability", "max_offset_m", "max_search_m"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not np.isfinite(v) or v < 0:
                raise ValueError(f"{name}: {v!r}, expected a finite number >= 0")


@dataclass(frozen=True)
class LGPRNetRunConfig(TrackerConfig):
    """How ``localize_run`` drives the localizer, and its tracker (TrackerConfig of
    src.runtime.lgpr.tracking: the plain constant-velocity tracker, the fixes' own yaws)."""

    every: int = 1  # localize every k-th frame (1: the sensor's 126 Hz)
    acquire_m: float = 0.0  # > 0: from a GPS prior or after a no-fix, search windows +-this along the track


def split_config(values: Mapping | None, where: str) -> tuple[LGPRNetConfig, LGPRNetRunConfig]:
    """One flat mapping of LGPRNetConfig and LGPRNetRunConfig keys -> both (unknown keys are an error)."""
    d = dict(values or {})
    loc_names = {f.name for f in fields(LGPRNetConfig)}
    names = loc_names | {f.name for f in fields(LGPRNetRunConfig)}
    if set(d) - names:
        raise ConfigError(f"{where}: unknown keys {sorted(set(d) - names)}; expected some of {sorted(names)}")
    return (from_mapping(LGPRNetConfig, {k: v for k, v in d.items() if k in loc_names}, where),
            from_mapping(LGPRNetRunConfig, {k: v for k, v in d.items() if k not in loc_names}, where))


def expected_metadata(geom: WindowGeometry) -> dict:
    """The ONNX metadata a model must carry to run with ``geom`` (written by LGPRNetModule.onnx_metadata)."""
    return {"model": MODEL_NAME, "format_version": FORMAT_VERSION, "input_shape": [geom.n_frames, *FRAME_SHAPE],
            "window_frames": geom.n_window, "window_length_m": geom.length_m, "array_width_m": geom.array_width_m,
            "rot_range_rad": geom.rot_range_rad, "normalisation": {"scale": geom.input_scale, "offset": 0.0}}


def graph_form(geom: WindowGeometry) -> tuple[list[TensorSpec], list[TensorSpec]]:
    """The inputs and outputs ``localize`` calls an LGPRNet graph with (module docstring)."""
    outs = (FLOAT, "tensor(double)")
    inputs = [TensorSpec(None, ((DYNAMIC, geom.n_frames, *FRAME_SHAPE),),
                         use=f"a batch of windows of N_W={geom.n_window} map frames + the target, float32")]
    outputs = [TensorSpec("pose", ((DYNAMIC, 3),), outs, "longitudinal, lateral, rotation per window"),
               TensorSpec("in_window", ((DYNAMIC,), (DYNAMIC, 1)), outs, "in-window probability per window")]
    return inputs, outputs


def _no_fix(reason: str, probability: float = 0.0) -> Fix:
    return Fix(status=NO_FIX, reason=reason, probability=float(probability) if np.isfinite(probability) else 0.0)


class LGPRNetLocalizer:
    """See module docstring.

    Args:
        model_path: exported LGPRNet ONNX file.
        map_frames: (N, 11, 369) LGPR map frames (int8 GMR as packed, or float counts).
        map_poses: (N, 3) vehicle poses (x, y, yaw) of the map frames (rear axle, UTM).
        geometry: window constants the model must have been trained with.
        config: LGPRNetConfig (or a mapping of its keys); keyword ``overrides`` replace its fields.
    """

    def __init__(self, model_path: str | Path, map_frames: np.ndarray, map_poses: np.ndarray,
                 geometry: WindowGeometry | None = None, config: LGPRNetConfig | Mapping | None = None,
                 array_offset_m: float = ARRAY_OFFSET_M, **overrides):
        base = from_mapping(LGPRNetConfig, config, "LGPRNetLocalizer config")
        self.cfg = cfg = from_mapping(LGPRNetConfig, {**asdict(base), **overrides}, "LGPRNetLocalizer")
        self.phases = int(cfg.phases)
        self.geom = geometry or WindowGeometry()
        inputs, outputs = graph_form(self.geom)
        self.model = OnnxModel(model_path, expected=expected_metadata(self.geom), threads=cfg.threads,
                               inputs=inputs, outputs=outputs)
        self.track = MapTrack(map_frames, vehicle_to_array(map_poses, array_offset_m))
        if self.track.length < self.geom.length_m:
            raise MapFormatError(f"map: {self.track.length:.2f} m long, shorter than one {self.geom.length_m} m window")
        self.min_probability, self.max_offset_m, self.array_offset_m = cfg.min_probability, cfg.max_offset_m, array_offset_m
        self._x = np.empty((1, self.geom.n_frames, *FRAME_SHAPE), dtype=np.float32)

    @classmethod
    def from_packed(cls, model_path: str | Path, packed_map_dir: str | Path, **kwargs) -> LGPRNetLocalizer:
        """A localizer on a packed GROUNDED run (``src.data.grounded.packer``) as the map."""
        from src.data.grounded.packer import open_packed

        run = open_packed(packed_map_dir)
        p = run.poses
        return cls(model_path, run.frames("gmr"), np.stack([p["x"], p["y"], p["yaw"]], -1), **kwargs)

    def window(self, coarse_pose, search_m: float = 0.0) -> tuple[np.ndarray | None, str]:
        """Window indices (K, N_W) around a coarse vehicle pose (K = ``phases`` unless ``search_m`` > 0:
        then the windows centred every half window length within +-``search_m``, each in every
        phase), each moved inward where it would run off the map, or (None, reason) for a coarse
        pose more than half a window beyond either end."""
        coarse = np.asarray(coarse_pose, dtype=float)
        if coarse.shape != (3,) or not np.isfinite(coarse).all():
            return None, f"coarse pose {coarse.shape} not a finite (x, y, yaw)"
        s, d, _ = self.track.project(vehicle_to_array(coarse, self.array_offset_m)[None, :2])
        if abs(d[0]) > self.max_offset_m:
            return None, f"coarse pose {abs(d[0]):.1f} m from the map track (max {self.max_offset_m} m)"
        half = 0.5 * self.geom.length_m
        if not -half <= s[0] <= self.track.length + half:
            return None, f"coarse pose {s[0]:.1f} m along a {self.track.length:.1f} m map: past the end of the map"
        try:
            search_m = float(search_m)
        except (TypeError, ValueError):
            return None, f"search_m {search_m!r} is not a number"
        if not np.isfinite(search_m) or search_m > self.cfg.max_search_m:
            return None, f"search_m {search_m:g} m beyond max_search_m {self.cfg.max_search_m:g} m (LGPRNetConfig)"
        n = int(np.ceil(max(search_m, 0.0) / half))
        offsets = np.linspace(-n, n, 2 * n + 1) * min(half, float(search_m) / max(n, 1))
        if self.phases > 1:  # phase k of p moves the frames k/p of a spacing (k > p/2: backwards)
            k = np.arange(self.phases)
            spacing = self.geom.length_m / max(self.geom.n_window - 1, 1)
            phase = np.where(k <= self.phases // 2, k, k - self.phases) * spacing / self.phases
            offsets = (offsets[:, None] + phase[None, :]).ravel()
        # near a map end the window is moved inward (the target may lie anywhere in it), not dropped
        centres = np.unique(np.clip(s[0] + offsets, half, max(half, self.track.length - half)).round(3))
        idx, valid = self.track.window_indices(centres, self.geom)
        if not valid.any():
            return None, "window runs past the end of the map"
        return idx[valid], ""

    def localize(self, target_frame: np.ndarray, coarse_pose, search_m: float = 0.0) -> Fix:
        """Vehicle pose of one target frame given a coarse vehicle pose; "no fix" on bad input or a
        failed inference, never an exception (module doc).
        ``search_m`` > 0: acquisition over windows within +-search_m along the track (module doc)."""
        try:
            return self._localize(target_frame, coarse_pose, search_m)
        except Exception as exc:  # noqa: BLE001 - the control loop gets a reason, never an exception
            return _no_fix(f"localization failed: {type(exc).__name__}: {exc}")

    def _localize(self, target_frame, coarse_pose, search_m) -> Fix:
        frame = np.asarray(target_frame)
        if frame.shape != FRAME_SHAPE:
            return _no_fix(f"target frame shape {frame.shape}, expected {FRAME_SHAPE}")
        if not np.issubdtype(frame.dtype, np.number) or not np.isfinite(frame).all():
            return _no_fix("target frame has non-finite values")
        idx, reason = self.window(coarse_pose, search_m)
        if idx is None:
            return _no_fix(reason)
        x = self._x if len(idx) == 1 else np.empty((len(idx), *self._x.shape[1:]), dtype=np.float32)
        build_inputs(self.track, idx, np.broadcast_to(frame, (len(idx), *FRAME_SHAPE)), self.geom, out=x)
        out = self.model(x)
        if len(out) != 2:
            return _no_fix(f"model returned {len(out)} outputs, expected (pose, in_window)")
        pose, prob = np.asarray(out[0]), np.ravel(out[1])
        if pose.shape != (len(idx), 3) or prob.shape != (len(idx),):
            return _no_fix(f"model output shapes pose {pose.shape}, in_window {np.shape(out[1])} for "
                           f"{len(idx)} windows; expected ({len(idx)}, 3) and ({len(idx)},)")
        if not np.isfinite(pose).all() or not np.isfinite(prob).all():
            return _no_fix("model output not finite (failed inference)")
        if (prob < 0).any() or (prob > 1).any() or np.abs(pose - 0.5).max() > POSE_LABEL_LIMIT:
            return _no_fix(f"model output out of range: in-window probability in [{prob.min():.3g}, {prob.max():.3g}], "
                           f"pose labels in [{pose.min():.3g}, {pose.max():.3g}]; expected [0, 1] (failed inference)")
        best = int(np.argmax(prob))
        p = float(prob[best])
        if p < self.min_probability:
            return _no_fix(f"in-window probability {p:.2f} < {self.min_probability}", p)
        array_pose = decode_poses(self.track, idx[best:best + 1], pose[best:best + 1], self.geom)[0]
        s_win = (float(self.track.s[idx[best, 0]]), float(self.track.s[idx[best, -1]]))
        x, y, yaw = (float(v) for v in array_to_vehicle(array_pose, self.array_offset_m))
        return Fix(x, y, yaw, status=OK, probability=p, window_s=s_win)


def localize_run(localizer: LGPRNetLocalizer, packed_target_dir: str | Path,
                 cfg: LGPRNetRunConfig | Mapping | None = None, odometry: Odometry | None = None,
                 **overrides) -> dict[str, np.ndarray]:
    """Run ``localizer`` causally along a packed target run (6.3.1; policy in the module docstring).

    ``cfg``: LGPRNetRunConfig (or a mapping of its keys); keyword ``overrides`` replace its fields.
    ``odometry``: the target run's wheel encoders and IMU, for ``fusion: ekf`` (5.4.3).

    Returns arrays per localized frame: ``frame_id``, ``timestamp``, ``estimate`` (N, 3) vehicle
    poses (NaN where no fix), ``ok``, ``probability``, ``prior`` (N, 3) the coarse pose used (on a
    "no fix" frame: what a consumer coasts on), ``source`` ('track' or 'gps'), ``window_s`` (N, 2)
    arc lengths of the first and last frame of the window of each fix (NaN without one), and
    ``truth`` (N, 3) the packed ground truth (for evaluation only; never used to localize).
    """
    from src.data.grounded.packer import open_packed

    base = from_mapping(LGPRNetRunConfig, cfg, "lgprnet localize_run cfg")
    cfg = from_mapping(LGPRNetRunConfig, {**asdict(base), **overrides}, "lgprnet localize_run")
    limit = localizer.cfg.max_search_m
    if not isinstance(cfg.acquire_m, (int, float)) or not 0 <= cfg.acquire_m <= limit:
        raise ConfigError(f"lgprnet localize_run: acquire_m {cfg.acquire_m!r}; expected a number in [0, {limit:g}] "
                          "m (LGPRNetConfig.max_search_m)")
    run = open_packed(packed_target_dir)
    p = run.poses
    frames = run.frames("gmr")
    t_all = np.asarray(p["timestamp"], dtype=float)
    gps = array_to_vehicle(np.stack([p["lgpr_utm_x"], p["lgpr_utm_y"], p["lgpr_yaw"]], -1), localizer.array_offset_m)
    rows = np.arange(0, len(run), max(int(cfg.every), 1))
    est = np.full((len(rows), 3), np.nan)
    prior = np.empty((len(rows), 3))
    ok = np.zeros(len(rows), dtype=bool)
    prob = np.zeros(len(rows))
    window_s = np.full((len(rows), 2), np.nan)
    source = np.empty(len(rows), dtype=object)
    # the tracked point is the rear axle (lever 0): the committed LGPRNet results were measured so
    tracker = Tracker(cfg, lever_m=(0.0, 0.0), odometry=odometry)
    for k, i in enumerate(rows):
        pred = tracker.predict(t_all[i], gps[i])
        prior[k], source[k] = pred.pose, pred.source
        fix = localizer.localize(frames[i], pred.pose, search_m=cfg.acquire_m if pred.searching else 0.0)
        fix, estimate = tracker.update(fix)
        ok[k], prob[k] = fix.ok, fix.probability
        if fix.ok:
            est[k] = estimate
            window_s[k] = fix.window_s
    truth = np.stack([p["x"], p["y"], p["yaw"]], -1)[rows]
    return {"frame_id": run.frame_ids[rows], "timestamp": t_all[rows], "estimate": est, "ok": ok,
            "probability": prob, "prior": prior, "source": source.astype(str), "window_s": window_s, "truth": truth}
