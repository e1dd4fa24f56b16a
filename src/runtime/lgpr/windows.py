"""LGPRNet windows and window-relative labels, numpy only (thesis 5.6.1-5.6.2).

Shared by the training dataset (``src.learning.lgprnet.windows``) and the car runtime
(``src.runtime.lgpr.lgprnet_localizer``): one implementation of the geometry.

A map is a *track*: the LGPR array poses (x, y, yaw) of the map run's frames, with their
cumulative arc length ``s``. A window of ``n_window`` (N_W) map frames is linearly spaced in arc
length over ``length_m`` around a coarse pose (5.6.1). Labels relative to the window (5.6.2):

- longitudinal: (s_target - s_first) / (s_last - s_first), in [0, 1] when the target is inside;
- lateral: 0.5 + d / array_width, d the signed offset (left positive, REP-103) of the target
  array from the map track, so [0, 1] spans -50% .. +50% overlap of the 1.52 m array;
- rotation: 0.5 + dyaw / (2 rot_range), dyaw the target yaw minus the map track's yaw at the
  target's arc position. The thesis takes the window centre's yaw; the local track yaw is what
  the frames can tell apart, and it makes the pose decode exact on curved roads.

Network input (5.6.2): (N_F = N_W + 1, N_C, N_D) float32, the N_W map frames then the target,
each int8 frame times ``input_scale``.

A ``MapTrack`` refuses (``MapFormatError``) frames of the wrong shape or dtype, float frames with
NaN or inf, and non-finite poses; ``WindowGeometry`` refuses non-positive or non-finite constants
(``ConfigError``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from src.geometry.angles import angle_diff, wrap_to_pi
from src.maps.errors import MapFormatError
from src.utils.config import ConfigError

#: LGPR array width in metres (5.4.1; synthetic radar ``array_width_m``).
ARRAY_WIDTH_M = 1.52
#: LGPR array behind the rear axle, metres (calibration vehicle_to_lgpr).
ARRAY_OFFSET_M = 1.10
FRAME_SHAPE = (11, 369)


@dataclass(frozen=True)
class WindowGeometry:
    """The window and label constants of one trained model (stored in its ONNX metadata)."""

    n_window: int = 9            # N_W map frames; N_F = N_W + 1 with the target (5.6.2)
    length_m: float = 3.5        # window length, thesis optimum (Fig. 5-11)
    array_width_m: float = ARRAY_WIDTH_M
    rot_range_rad: float = 0.05  # ours: rotation label 0..1 spans +-rot_range (the dataset's yaw spread, 5.6.2)
    input_scale: float = 1.0 / 32.0

    def __post_init__(self):
        if isinstance(self.n_window, bool) or int(self.n_window) != self.n_window or self.n_window < 2:
            raise ConfigError(f"WindowGeometry n_window: {self.n_window!r}, expected an integer >= 2")
        for name in ("length_m", "array_width_m", "rot_range_rad", "input_scale"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not np.isfinite(v) or v <= 0:
                raise ConfigError(f"WindowGeometry {name}: {v!r}, expected a finite number > 0")

    @property
    def n_frames(self) -> int:
        return self.n_window + 1


def vehicle_to_array(poses: np.ndarray, offset_m: float = ARRAY_OFFSET_M) -> np.ndarray:
    """Rear-axle poses (x, y, yaw) -> LGPR array poses ``offset_m`` behind the axle."""
    p = np.array(poses, dtype=float, copy=True)
    p[..., 0] -= offset_m * np.cos(p[..., 2])
    p[..., 1] -= offset_m * np.sin(p[..., 2])
    return p


def array_to_vehicle(poses: np.ndarray, offset_m: float = ARRAY_OFFSET_M) -> np.ndarray:
    """LGPR array poses -> rear-axle poses (inverse of ``vehicle_to_array``)."""
    return vehicle_to_array(poses, -offset_m)


class MapTrack:
    """The arc-length parametrised array track of a map run (frames + array poses)."""

    def __init__(self, frames: np.ndarray, array_poses: np.ndarray):
        try:
            array_poses = np.asarray(array_poses, dtype=float)
        except (TypeError, ValueError):
            raise MapFormatError(f"map poses: {type(array_poses).__name__}, expected (N, 3) finite (x, y, yaw)") from None
        if not hasattr(frames, "ndim"):
            frames = np.asarray(frames)
        if frames.ndim != 3 or frames.shape[1:] != FRAME_SHAPE:
            raise MapFormatError(f"map frames: shape {frames.shape}, expected (N, 11, 369)")
        if not np.issubdtype(frames.dtype, np.number) or np.issubdtype(frames.dtype, np.complexfloating):
            raise MapFormatError(f"map frames: dtype {frames.dtype}, expected int8 GMR or float counts")
        if np.issubdtype(frames.dtype, np.floating):  # int8 (packed GMR) cannot hold NaN
            bad = ~np.isfinite(frames).all(axis=(1, 2))
            if bad.any():
                raise MapFormatError(f"map frames: {int(bad.sum())} of {len(frames)} frames contain NaN or inf "
                                     f"(first: frame {int(np.flatnonzero(bad)[0])}); expected finite values")
        if array_poses.shape != (len(frames), 3) or not np.isfinite(array_poses).all():
            raise MapFormatError(f"map poses: shape {array_poses.shape}, expected ({len(frames)}, 3) finite (x, y, yaw)")
        if len(frames) < 2:
            raise MapFormatError("map: fewer than 2 frames")
        self.frames = frames
        self.poses = array_poses
        step = np.hypot(np.diff(array_poses[:, 0]), np.diff(array_poses[:, 1]))
        self.s = np.concatenate([[0.0], np.cumsum(step)])
        self.yaw_unwrapped = np.unwrap(array_poses[:, 2])
        self._tree = cKDTree(array_poses[:, :2])

    @property
    def length(self) -> float:
        return float(self.s[-1])

    def project(self, xy: np.ndarray):
        """Arc length, signed lateral offset (left +) and nearest index of points (M, 2) on the track."""
        xy = np.atleast_2d(np.asarray(xy, dtype=float))
        _, i = self._tree.query(xy)
        i = np.minimum(i, len(self.s) - 1)  # no neighbour (index N) when the distance overflows (1e300)
        yaw = self.poses[i, 2]
        dx, dy = xy[:, 0] - self.poses[i, 0], xy[:, 1] - self.poses[i, 1]
        c, s_ = np.cos(yaw), np.sin(yaw)
        return self.s[i] + c * dx + s_ * dy, -s_ * dx + c * dy, i

    def pose_at(self, s: np.ndarray) -> np.ndarray:
        """Track pose (x, y, yaw) interpolated at arc lengths ``s``, clamped to the map."""
        s = np.asarray(s, dtype=float)
        x = np.interp(s, self.s, self.poses[:, 0])
        y = np.interp(s, self.s, self.poses[:, 1])
        yaw = wrap_to_pi(np.interp(s, self.s, self.yaw_unwrapped))
        return np.stack([x, y, yaw], axis=-1)

    def window_indices(self, s_centre: np.ndarray, geom: WindowGeometry) -> tuple[np.ndarray, np.ndarray]:
        """Map frame indices (M, N_W) of windows centred at ``s_centre`` and a validity mask (M,).

        A window is invalid where it would run off either end of the map.
        """
        s_centre = np.atleast_1d(np.asarray(s_centre, dtype=float))
        offsets = np.linspace(-0.5, 0.5, geom.n_window) * geom.length_m
        want = s_centre[:, None] + offsets[None, :]
        idx = np.clip(np.searchsorted(self.s, want), 1, len(self.s) - 1)
        closer_left = (want - self.s[idx - 1]) < (self.s[idx] - want)
        idx = idx - closer_left.astype(idx.dtype)
        tol = 0.5 * geom.length_m / max(geom.n_window - 1, 1)
        valid = (want[:, 0] >= -tol) & (want[:, -1] <= self.s[-1] + tol)
        # a window of duplicate frames (stationary map vehicle) cannot be localised against
        valid &= self.s[idx[:, -1]] - self.s[idx[:, 0]] > 0.5 * geom.length_m
        return idx, valid


def window_labels(track: MapTrack, idx: np.ndarray, target_array: np.ndarray, geom: WindowGeometry,
                  projected: tuple[np.ndarray, np.ndarray] | None = None):
    """Labels (M, 3) in label units, in-window flags (M,) and metres per label unit (M, 3).

    ``idx`` (M, N_W) window indices, ``target_array`` (M, 3) true array poses of the targets;
    ``projected`` their (arc length, lateral offset) on the track when already known.
    """
    target_array = np.atleast_2d(target_array)
    s_t, d = projected if projected is not None else track.project(target_array[:, :2])[:2]
    s0, s1 = track.s[idx[:, 0]], track.s[idx[:, -1]]
    span = np.maximum(s1 - s0, 1e-6)
    lon = (s_t - s0) / span
    lat = 0.5 + d / geom.array_width_m
    dyaw = angle_diff(target_array[:, 2], track.pose_at(s_t)[:, 2])
    rot = 0.5 + dyaw / (2.0 * geom.rot_range_rad)
    inside = (lon >= 0.0) & (lon <= 1.0) & (np.abs(d) <= 0.5 * geom.array_width_m)
    labels = np.clip(np.stack([lon, lat, rot], axis=-1), 0.0, 1.0).astype(np.float32)
    scale = np.stack([span, np.full_like(span, geom.array_width_m), np.full_like(span, 2.0 * geom.rot_range_rad)], -1)
    return labels, inside, scale.astype(np.float32)


def decode_poses(track: MapTrack, idx: np.ndarray, outputs: np.ndarray, geom: WindowGeometry) -> np.ndarray:
    """Network outputs (M, 3) (longitudinal, lateral, rotation in [0, 1]) -> array poses (M, 3)."""
    outputs = np.atleast_2d(np.asarray(outputs, dtype=float))
    s0, s1 = track.s[idx[:, 0]], track.s[idx[:, -1]]
    base = track.pose_at(s0 + outputs[:, 0] * (s1 - s0))
    d = (outputs[:, 1] - 0.5) * geom.array_width_m
    x = base[:, 0] - np.sin(base[:, 2]) * d
    y = base[:, 1] + np.cos(base[:, 2]) * d
    yaw = wrap_to_pi(base[:, 2] + (outputs[:, 2] - 0.5) * 2.0 * geom.rot_range_rad)
    return np.stack([x, y, yaw], axis=-1)


def build_inputs(track: MapTrack, idx: np.ndarray, targets: np.ndarray, geom: WindowGeometry,
                 out: np.ndarray | None = None) -> np.ndarray:
    """Stack windows and targets into network inputs (M, N_F, 11, 369) float32.

    ``targets`` (M, 11, 369) target frames (int8 or float counts).
    """
    m = len(idx)
    if targets.shape != (m, *FRAME_SHAPE):
        raise ValueError(f"target frames: shape {targets.shape}, expected ({m}, 11, 369)")
    if out is None:
        out = np.empty((m, geom.n_frames, *FRAME_SHAPE), dtype=np.float32)
    flat = np.sort(np.unique(idx))
    # one gather from the (memory-mapped) map in increasing order, then index into it
    block = np.asarray(track.frames[flat])
    np.multiply(block[np.searchsorted(flat, idx)], geom.input_scale, out=out[:, : geom.n_window], casting="unsafe")
    np.multiply(targets, geom.input_scale, out=out[:, geom.n_window], casting="unsafe")
    return out
