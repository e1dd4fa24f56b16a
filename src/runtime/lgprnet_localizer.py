"""LGPRNet localizer on the car: ONNX model + LGPR map -> vehicle poses (thesis 5.6, 6.3.1).

``LGPRNetLocalizer`` loads an exported LGPRNet (``src.runtime.onnx_model.OnnxModel``), refusing a
file whose metadata (model, input shape, window size and length, label ranges, normalisation)
does not match its ``WindowGeometry``, and refuses a map shorter than one window. For a live
target frame and a coarse vehicle pose (GPS or the previous estimate, 5.6.1) it builds the
window of N_W map frames around the coarse pose, runs the network and decodes the
window-relative output into a world pose of the vehicle (rear axle), with the in-window
probability. Bad input (wrong frame shape, non-finite values, a coarse pose off the map or a
window past its end) and a low in-window probability give a ``Fix`` with ``ok=False`` and the
reason: "no fix", never a wrong pose and never an exception.

``localize_run`` runs it causally along a packed target run (each estimate uses only frames up
to its time, 6.3.1): the prior is the previous estimate, or the LGPR unit's own GPS
(``lgpr_utm_x, lgpr_utm_y, lgpr_yaw``) at the start and after a "no fix".
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from src.runtime.lgpr_windows_np import (
    ARRAY_OFFSET_M,
    FRAME_SHAPE,
    MapTrack,
    WindowGeometry,
    array_to_vehicle,
    build_inputs,
    decode_poses,
    vehicle_to_array,
)
from src.runtime.onnx_model import OnnxModel

MODEL_NAME = "lgprnet"
FORMAT_VERSION = 1


def expected_metadata(geom: WindowGeometry) -> dict:
    """The ONNX metadata a model must carry to run with ``geom`` (written by LGPRNetModule.onnx_metadata)."""
    return {"model": MODEL_NAME, "format_version": FORMAT_VERSION, "input_shape": [geom.n_frames, *FRAME_SHAPE],
            "window_frames": geom.n_window, "window_length_m": geom.length_m, "array_width_m": geom.array_width_m,
            "rot_range_rad": geom.rot_range_rad, "normalisation": {"scale": geom.input_scale, "offset": 0.0}}


@dataclass(frozen=True)
class Fix:
    """One localizer result: ``pose`` (x, y, yaw) of the vehicle when ``ok``, else None and ``reason``."""

    ok: bool
    pose: np.ndarray | None
    probability: float
    reason: str = ""


def _no_fix(reason: str, probability: float = 0.0) -> Fix:
    return Fix(False, None, float(probability), reason)


class LGPRNetLocalizer:
    """See module docstring.

    Args:
        model_path: exported LGPRNet ONNX file.
        map_frames: (N, 11, 369) LGPR map frames (int8 GMR as packed, or float counts).
        map_poses: (N, 3) vehicle poses (x, y, yaw) of the map frames (rear axle, UTM).
        geometry: window constants the model must have been trained with.
        min_probability: in-window probability below which the result is "no fix".
        max_offset_m: coarse poses farther than this from the map track are "no fix".
    """

    def __init__(self, model_path: str | Path, map_frames: np.ndarray, map_poses: np.ndarray,
                 geometry: WindowGeometry | None = None, min_probability: float = 0.5, max_offset_m: float = 2.0,
                 array_offset_m: float = ARRAY_OFFSET_M, threads: int = 1):
        self.geom = geometry or WindowGeometry()
        self.model = OnnxModel(model_path, expected=expected_metadata(self.geom), threads=threads)
        self.track = MapTrack(map_frames, vehicle_to_array(map_poses, array_offset_m))
        if self.track.length < self.geom.length_m:
            raise ValueError(f"map: {self.track.length:.2f} m long, shorter than one {self.geom.length_m} m window")
        self.min_probability, self.max_offset_m, self.array_offset_m = min_probability, max_offset_m, array_offset_m
        self._x = np.empty((1, self.geom.n_frames, *FRAME_SHAPE), dtype=np.float32)

    @classmethod
    def from_packed(cls, model_path: str | Path, packed_map_dir: str | Path, **kwargs) -> LGPRNetLocalizer:
        """A localizer on a packed GROUNDED run (``src.data.grounded.packer``) as the map."""
        from src.data.grounded.packer import open_packed

        run = open_packed(packed_map_dir)
        p = run.poses
        return cls(model_path, run.frames("gmr"), np.stack([p["x"], p["y"], p["yaw"]], -1), **kwargs)

    def window(self, coarse_pose) -> tuple[np.ndarray | None, str]:
        """Window indices (1, N_W) around a coarse vehicle pose, or (None, reason)."""
        coarse = np.asarray(coarse_pose, dtype=float)
        if coarse.shape != (3,) or not np.isfinite(coarse).all():
            return None, f"coarse pose {coarse.shape} not a finite (x, y, yaw)"
        s, d, _ = self.track.project(vehicle_to_array(coarse, self.array_offset_m)[None, :2])
        if abs(d[0]) > self.max_offset_m:
            return None, f"coarse pose {abs(d[0]):.1f} m from the map track (max {self.max_offset_m} m)"
        idx, valid = self.track.window_indices(s, self.geom)
        if not valid[0]:
            return None, "window runs past the end of the map"
        return idx, ""

    def localize(self, target_frame: np.ndarray, coarse_pose) -> Fix:
        """Vehicle pose of one target frame given a coarse vehicle pose; "no fix" on bad input."""
        frame = np.asarray(target_frame)
        if frame.shape != FRAME_SHAPE:
            return _no_fix(f"target frame shape {frame.shape}, expected {FRAME_SHAPE}")
        if not np.issubdtype(frame.dtype, np.number) or not np.isfinite(frame).all():
            return _no_fix("target frame has non-finite values")
        idx, reason = self.window(coarse_pose)
        if idx is None:
            return _no_fix(reason)
        build_inputs(self.track, idx, frame[None], self.geom, out=self._x)
        pose, prob = self.model(self._x)
        p = float(np.ravel(prob)[0])
        if not np.isfinite(pose).all() or not np.isfinite(p):
            return _no_fix("model output not finite")
        if p < self.min_probability:
            return _no_fix(f"in-window probability {p:.2f} < {self.min_probability}", p)
        array_pose = decode_poses(self.track, idx, pose, self.geom)[0]
        return Fix(True, array_to_vehicle(array_pose, self.array_offset_m), p)


def localize_run(localizer: LGPRNetLocalizer, packed_target_dir: str | Path, every: int = 1) -> dict[str, np.ndarray]:
    """Run ``localizer`` causally along a packed target run (6.3.1).

    Returns arrays per localized frame: ``frame_id``, ``timestamp``, ``estimate`` (N, 3) vehicle
    poses (NaN where no fix), ``ok``, ``probability``, ``prior`` (N, 3) the coarse pose used, and
    ``truth`` (N, 3) the packed ground truth (for evaluation only; never used to localize).
    """
    from src.data.grounded.packer import open_packed

    run = open_packed(packed_target_dir)
    p = run.poses
    frames = run.frames("gmr")
    gps = array_to_vehicle(np.stack([p["lgpr_utm_x"], p["lgpr_utm_y"], p["lgpr_yaw"]], -1), localizer.array_offset_m)
    rows = np.arange(0, len(run), max(int(every), 1))
    est = np.full((len(rows), 3), np.nan)
    prior = np.empty((len(rows), 3))
    ok = np.zeros(len(rows), dtype=bool)
    prob = np.zeros(len(rows))
    last = None
    for k, i in enumerate(rows):
        prior[k] = gps[i] if last is None else last
        fix = localizer.localize(frames[i], prior[k])
        ok[k], prob[k] = fix.ok, fix.probability
        if fix.ok:
            est[k] = last = fix.pose
        else:
            last = None
    truth = np.stack([p["x"], p["y"], p["yaw"]], -1)[rows]
    return {"frame_id": run.frame_ids[rows], "timestamp": np.asarray(p["timestamp"])[rows], "estimate": est,
            "ok": ok, "probability": prob, "prior": prior, "truth": truth}
