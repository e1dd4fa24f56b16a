"""The LGPR map "tunnel" and 5-DOF frame interpolation in it (thesis 5.4.2, "Map Creation").

Map creation records every sweep in sequence, "a 3D tunnel of dimension 11 x 369 x N", each sweep
labelled with a pose. To correlate a live sweep against the map at *any* pose (x, y, roll, pitch,
yaw) the map frame is interpolated from the tunnel (5.4.2, "Localization"):

1. every live channel's footprint (array geometry: ``lever`` behind the rear axle, channels at
   y_c = (c - 5) * 1.52 / 11, channel 0 rightmost) is placed in the world by the hypothesis pose;
2. the footprint is projected into tunnel coordinates: along-track s (fractional map frame index,
   found through the tunnel's arc length and refined in the local frames of the two neighbouring
   map sweeps) and cross-track l (metres left of the mapped array centre);
3. the predicted channel is bilinear in (s, l) between map frames j, j+1 and map channels k, k+1;
4. roll and pitch raise or lower each channel by dh; as in the simulator (src/sim/lgpr/radar.py)
   that delays its return by dh / sqrt(eps) / dz bins, so the map channel is shifted in depth by
   the difference between the hypothesis's dh and the dh the map sweep was recorded with.

A footprint whose (s, l) falls outside the tunnel (before the first or after the last sweep, or
beyond the outer channels) does not overlap the map; the number that do is the overlap u (5.4.2).

``TunnelLookup`` (steps 1-4 as indices and weights) is shared with the fast correlation path of
``src.runtime.lgpr.correlation`` so both read the same geometry.

A map with NaN or inf in a sweep is refused at construction (``MapFormatError`` naming the first
bad sweep), not masked: one NaN in a sweep makes every correlation against it NaN (the inner
products of Eq. 5.1 sum over all bins), and a hole in the tunnel would silently shift the arc
length of the sweeps after it. Sweeps beyond ``MAX_ABS_VALUE`` (their energies overflow float32)
and non-finite poses are refused the same way.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from src.maps.errors import MapFormatError

EDGE_TOL = 1e-3  # channel units: a footprint on the outermost mapped channel still overlaps
MAX_ABS_VALUE = 1e9  # ours: GMR sweeps are int8; beyond this the float32 energies (sum of squares) overflow


@dataclass(frozen=True)
class ArrayGeometry:
    """The LGPR array on the vehicle (thesis 5.4.1, 6.5.2; calibration vehicle_to_lgpr)."""

    n_channels: int = 11
    n_bins: int = 369
    array_width_m: float = 1.52
    lever_x_m: float = -1.10  # array centre in the vehicle frame (rear-axle origin)
    lever_y_m: float = 0.0
    lever_z_m: float = 0.02  # mount 0.32 m minus axle height 0.30 m
    depth_window_m: float = 3.0
    nominal_permittivity: float = 6.25

    @property
    def channel_pitch_m(self) -> float:
        return self.array_width_m / self.n_channels

    @property
    def channel_offsets(self) -> np.ndarray:
        return (np.arange(self.n_channels) - (self.n_channels - 1) / 2.0) * self.channel_pitch_m

    @property
    def bins_per_metre_height(self) -> float:
        """Depth bins a channel's return moves per metre of array height change."""
        return self.n_bins / self.depth_window_m / np.sqrt(self.nominal_permittivity)

    def channel_points(self, x, y, yaw, roll=0.0, pitch=0.0):
        """World footprints (..., C) fx, fy and height change dh of each channel for vehicle poses.

        The array is rigid with the body, rotated ZYX (yaw, pitch, roll) about the rear axle.
        """
        x, y, yaw, roll, pitch = np.broadcast_arrays(*(np.asarray(a, dtype=np.float64) for a in (x, y, yaw, roll, pitch)))
        x, y, yaw, roll, pitch = (a[..., None] for a in (x, y, yaw, roll, pitch))
        vx, vz = self.lever_x_m, self.lever_z_m
        vy = self.lever_y_m + self.channel_offsets
        cy, sy, cp, sp, cr, sr = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch), np.cos(roll), np.sin(roll)
        wx = cy * cp * vx + (cy * sp * sr - sy * cr) * vy + (cy * sp * cr + sy * sr) * vz
        wy = sy * cp * vx + (sy * sp * sr + cy * cr) * vy + (sy * sp * cr - cy * sr) * vz
        wz = -sp * vx + cp * sr * vy + cp * cr * vz
        return x + wx, y + wy, wz - vz

    def array_centre(self, x, y, yaw):
        """Planar array centre for vehicle poses (roll = pitch = 0)."""
        c, s = np.cos(yaw), np.sin(yaw)
        return x + c * self.lever_x_m - s * self.lever_y_m, y + s * self.lever_x_m + c * self.lever_y_m

    def vehicle_from_array(self, ax, ay, yaw):
        """Inverse of ``array_centre``: vehicle origin from the array centre and heading."""
        c, s = np.cos(yaw), np.sin(yaw)
        return ax - (c * self.lever_x_m - s * self.lever_y_m), ay - (s * self.lever_x_m + c * self.lever_y_m)


@dataclass
class TunnelLookup:
    """Where footprints fall in the tunnel: bilinear corners and weights, depth shift, overlap.

    Arrays have the footprints' shape: frame j (the corner pair is j, j+1) with weight t on j+1,
    channel k (pair k, k+1) with weight w on k+1, depth shift ``shift`` in bins, ``inside``.
    """

    j: np.ndarray
    t: np.ndarray
    k: np.ndarray
    w: np.ndarray
    shift: np.ndarray
    inside: np.ndarray


class LgprMap:
    """A mapped run: sweeps (N, C, D) and the vehicle pose of each (x, y, yaw, roll, pitch).

    Sweeps closer than ``min_spacing_m`` (array-centre travel) to the previous kept sweep are
    dropped, so the tunnel advances monotonically (a stopped vehicle adds nothing).
    """

    def __init__(self, frames, x, y, yaw, roll=None, pitch=None, geometry: ArrayGeometry | None = None,
                 min_spacing_m: float = 0.01):
        g = self.geometry = geometry or ArrayGeometry()
        frames = np.asarray(frames)
        if frames.ndim != 3 or frames.shape[1:] != (g.n_channels, g.n_bins):
            raise MapFormatError(f"map frames: shape {frames.shape}, expected (N, {g.n_channels}, {g.n_bins})")
        if not np.issubdtype(frames.dtype, np.number) or np.issubdtype(frames.dtype, np.complexfloating):
            raise MapFormatError(f"map frames: dtype {frames.dtype}, expected int8 GMR or real-valued sweeps")
        if np.issubdtype(frames.dtype, np.floating):  # int8 (packed GMR) holds neither NaN nor overflow
            bad = ~(np.abs(frames) <= MAX_ABS_VALUE).all(axis=(1, 2))  # NaN compares False
            if bad.any():
                first = int(np.flatnonzero(bad)[0])
                raise MapFormatError(f"map frames: {int(bad.sum())} of {len(frames)} sweeps contain NaN, inf or "
                                     f"values beyond +-{MAX_ABS_VALUE:g} (first: sweep {first}); expected finite "
                                     "sweeps (a NaN sweep makes every correlation against it NaN)")
        try:
            x, y, yaw = (np.asarray(a, dtype=np.float64).ravel() for a in (x, y, yaw))
            n = frames.shape[0]
            roll = np.zeros(n) if roll is None else np.asarray(roll, dtype=np.float64).ravel()
            pitch = np.zeros(n) if pitch is None else np.asarray(pitch, dtype=np.float64).ravel()
        except (TypeError, ValueError) as err:
            raise MapFormatError(f"map poses: not numeric ({err}); expected N values each of x, y, yaw[, roll, pitch]") from None
        for name, a in (("x", x), ("y", y), ("yaw", yaw), ("roll", roll), ("pitch", pitch)):
            if a.shape != (n,):
                raise MapFormatError(f"map poses: {name} has {a.shape[0]} values for {n} frames")
            if not np.all(np.isfinite(a)):
                raise MapFormatError(f"map poses: {name} contains NaN or inf")
        if n < 2:
            raise MapFormatError(f"map: {n} frame(s); a tunnel needs at least 2")
        if not (isinstance(min_spacing_m, (int, float)) and np.isfinite(min_spacing_m) and min_spacing_m >= 0):
            raise MapFormatError(f"map: min_spacing_m {min_spacing_m!r}; expected a finite number >= 0")
        cx, cy = g.array_centre(x, y, yaw)
        keep = _thin(cx, cy, min_spacing_m)
        if keep.size < 2:
            raise MapFormatError("map: the array moved less than min_spacing_m over the whole run")
        self.frames = np.ascontiguousarray(frames[keep], dtype=np.float32)
        self.x, self.y, self.yaw, self.roll, self.pitch = (a[keep] for a in (x, y, yaw, roll, pitch))
        self.source_index = keep
        self.centre = np.stack([cx[keep], cy[keep]], axis=1)
        self.u = np.stack([np.cos(self.yaw), np.sin(self.yaw)], axis=1)  # along-track unit vector
        self.n = np.stack([-self.u[:, 1], self.u[:, 0]], axis=1)  # left normal
        self.arc = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(self.centre, axis=0), axis=1))]
        _, _, dh = g.channel_points(self.x, self.y, self.yaw, self.roll, self.pitch)
        self.dh = dh  # (N, C) height change each sweep was recorded with
        sh = lambda a, dj, dk: np.pad(a, ((0, dj), (0, dk)), mode="edge")[dj:, dk:]  # a[j + dj, k + dk]
        self._dh4 = np.stack([dh, sh(dh, 0, 1), sh(dh, 1, 0), sh(dh, 1, 1)], axis=-1)
        self.l0 = float(g.channel_offsets[0])
        self._tab = np.column_stack([self.centre, self.u, self.arc])
        self._tree = cKDTree(self.centre)
        self._gram()

    def __len__(self) -> int:
        return self.frames.shape[0]

    # -- construction from GROUNDED runs -------------------------------------------------------
    @classmethod
    def from_packed(cls, packed, poses: str = "ground_truth", geometry: ArrayGeometry | None = None,
                    min_spacing_m: float = 0.01) -> LgprMap:
        """A map from a packed GROUNDED run (``src.data.grounded.open_packed``).

        ``poses``: 'ground_truth' (RTK vehicle pose with roll and pitch) or 'lgpr_gps' (the LGPR
        unit's own GPS, which is the array pose: 5.4.2 "LGPR-GPS coordinates"; roll = pitch = 0).
        """
        g = geometry or ArrayGeometry()
        p = packed.poses
        frames = packed.frames("gmr")
        if poses == "ground_truth":
            return cls(frames, p["x"], p["y"], p["yaw"], p["roll"], p["pitch"], g, min_spacing_m)
        if poses == "lgpr_gps":
            missing = [c for c in ("lgpr_utm_x", "lgpr_utm_y", "lgpr_yaw") if c not in p]
            if missing:
                raise MapFormatError(f"{packed.out_dir}: packed poses lack {missing}; map poses='lgpr_gps' needs them")
            vx, vy = g.vehicle_from_array(p["lgpr_utm_x"], p["lgpr_utm_y"], p["lgpr_yaw"])
            return cls(frames, vx, vy, p["lgpr_yaw"], None, None, g, min_spacing_m)
        raise MapFormatError(f"map poses: {poses!r}, expected 'ground_truth' or 'lgpr_gps'")

    # -- geometry --------------------------------------------------------------------------------
    def nearest(self, px, py) -> np.ndarray:
        """Index of the map sweep whose array centre is nearest to each point."""
        i = self._tree.query(np.stack([np.ravel(px), np.ravel(py)], axis=1))[1]
        # a point so far away (1e300) that its distance overflows has no neighbour (index N): the
        # last sweep, whose distance then says how far off the map the point is
        return np.minimum(i, len(self) - 1).reshape(np.shape(px))

    def project(self, px, py, j_ref):
        """Tunnel coordinates of world points: (j, t, l, inside_along).

        ``j_ref`` (scalar or broadcastable) is a sweep near the points (e.g. ``nearest`` of the
        prior); the along-track index is found through the arc length, refined once in the local
        frame of the sweep found, then bracketed by the sweeps j, j+1 with fraction t.
        """
        px, py = np.asarray(px, dtype=np.float64), np.asarray(py, dtype=np.float64)
        last = len(self) - 1
        tab = self._tab  # per sweep: cx, cy, ux, uy, arc
        r = tab[np.asarray(j_ref, dtype=np.int64)]
        s_arc = r[..., 4] + (px - r[..., 0]) * r[..., 2] + (py - r[..., 1]) * r[..., 3]
        j = np.clip(np.searchsorted(self.arc, s_arc, side="right") - 1, 0, last - 1)
        r = tab[j]  # refine once in the local frame of the sweep found
        s_arc = r[..., 4] + (px - r[..., 0]) * r[..., 2] + (py - r[..., 1]) * r[..., 3]
        j = np.clip(np.searchsorted(self.arc, s_arc, side="right") - 1, 0, last - 1)
        for step in range(2):  # on curves the arc guess can land one sweep off: re-bracket once
            r0, r1 = tab[j], tab[j + 1]
            dx0, dy0 = px - r0[..., 0], py - r0[..., 1]
            dx1, dy1 = px - r1[..., 0], py - r1[..., 1]
            s0 = dx0 * r0[..., 2] + dy0 * r0[..., 3]
            s1 = dx1 * r1[..., 2] + dy1 * r1[..., 3]
            if step == 0:
                move = np.where((s0 < 0) & (j > 0), -1, np.where((s1 > 0) & (j < last - 1), 1, 0))
                if not move.any():
                    break
                j = j + move
        denom = s0 - s1
        t = np.where(denom > 1e-9, s0 / np.maximum(denom, 1e-9), 0.0)
        inside = (t >= -1e-6) & (t <= 1.0 + 1e-6)
        t = np.clip(t, 0.0, 1.0)
        l0 = dy0 * r0[..., 2] - dx0 * r0[..., 3]  # n = (-uy, ux)
        l1 = dy1 * r1[..., 2] - dx1 * r1[..., 3]
        return j, t, (1.0 - t) * l0 + t * l1, inside

    def lookup(self, x, y, yaw, roll=0.0, pitch=0.0, j_ref=None) -> TunnelLookup:
        """Bilinear corners, weights, depth shift and overlap of every channel of vehicle poses."""
        g = self.geometry
        fx, fy, dh = g.channel_points(x, y, yaw, roll, pitch)
        if j_ref is None:
            j_ref = self.nearest(fx, fy)
        j, t, l, inside = self.project(fx, fy, j_ref)
        kc = (l - self.l0) / g.channel_pitch_m  # fractional map channel
        inside &= (kc >= -EDGE_TOL) & (kc <= g.n_channels - 1 + EDGE_TOL)
        kc = np.clip(kc, 0.0, g.n_channels - 1)
        k = np.minimum(kc.astype(np.int64), g.n_channels - 2)
        w = kc - k
        h = self._dh4[j, k]  # dh of the corners (j,k) (j,k+1) (j+1,k) (j+1,k+1)
        dh_map = (1 - t) * ((1 - w) * h[..., 0] + w * h[..., 1]) + t * ((1 - w) * h[..., 2] + w * h[..., 3])
        shift = (dh - dh_map) * g.bins_per_metre_height
        return TunnelLookup(j, t, k, w, shift, inside)

    # -- interpolation (the reference implementation of the predicted frame) ----------------------
    def interpolate(self, x, y, yaw, roll=0.0, pitch=0.0):
        """Predicted map frame (C, D) float32 at one vehicle pose and the overlap mask (C,).

        Channels that do not overlap the tunnel are zero in the frame and False in the mask.
        """
        lk = self.lookup(float(x), float(y), float(yaw), float(roll), float(pitch))
        j, t, k, w = lk.j, lk.t[:, None], lk.k, lk.w[:, None]
        f = self.frames
        rows = ((1 - t) * ((1 - w) * f[j, k] + w * f[j, k + 1]) + t * ((1 - w) * f[j + 1, k] + w * f[j + 1, k + 1]))
        d = np.arange(self.geometry.n_bins, dtype=np.float64)
        out = np.zeros_like(rows, dtype=np.float32)
        for c in np.flatnonzero(lk.inside):  # B[d] = M[d - shift], edge bins extended
            out[c] = np.interp(d - lk.shift[c], d, rows[c])
        return out, lk.inside.copy()

    # -- energies for the fast correlation path ---------------------------------------------------
    def _gram(self) -> None:
        """Inner products between neighbouring map channels (for ||B||^2 of a bilinear blend)."""
        f = self.frames
        nxt = np.concatenate([f[1:], f[-1:]], axis=0)
        right = np.concatenate([f[:, 1:], f[:, -1:]], axis=1)
        right_nxt = np.concatenate([nxt[:, 1:], nxt[:, -1:]], axis=1)
        dot = lambda a, b: np.matmul(a[:, :, None, :], b[:, :, :, None])[..., 0, 0].astype(np.float64)
        self.e = dot(f, f)  # <M[j,k], M[j,k]>
        self.ck = dot(f, right)  # <M[j,k], M[j,k+1]>
        self.cj = dot(f, nxt)  # <M[j,k], M[j+1,k]>
        self.d1 = dot(f, right_nxt)  # <M[j,k], M[j+1,k+1]>
        self.d2 = dot(right, nxt)  # <M[j,k+1], M[j+1,k]>
        e, ck, cj = self.e, self.ck, self.cj
        sh = lambda a, dj, dk: np.pad(a, ((0, dj), (0, dk)), mode="edge")[dj:, dk:]
        self._quad = np.stack([e, sh(e, 0, 1), sh(e, 1, 0), sh(e, 1, 1), ck, sh(ck, 1, 0), cj, sh(cj, 0, 1),
                               self.d1, self.d2], axis=-1)

    def predicted_energy(self, lk: TunnelLookup) -> np.ndarray:
        """||B_c||^2 of the bilinear blend at each footprint (depth shift neglected: it only moves
        energy in depth)."""
        t, w = lk.t, lk.w
        a, b, c, d = (1 - t) * (1 - w), (1 - t) * w, t * (1 - w), t * w  # corners (j,k) (j,k+1) (j+1,k) (j+1,k+1)
        q = self._quad[lk.j, lk.k]  # (..., 10) inner products of the four corners
        return (a * a * q[..., 0] + b * b * q[..., 1] + c * c * q[..., 2] + d * d * q[..., 3]
                + 2 * (a * b * q[..., 4] + c * d * q[..., 5] + a * c * q[..., 6] + b * d * q[..., 7]
                       + a * d * q[..., 8] + b * c * q[..., 9]))

    def arc_window(self, j_ref: int, back_m: float, ahead_m: float) -> tuple[int, int]:
        """Sweep index range [lo, hi] covering arc length [arc[j_ref] - back, arc[j_ref] + ahead]."""
        lo = int(np.searchsorted(self.arc, self.arc[j_ref] - back_m, side="left")) - 1
        hi = int(np.searchsorted(self.arc, self.arc[j_ref] + ahead_m, side="right"))
        return max(lo, 0), min(hi, len(self) - 1)


def _thin(cx: np.ndarray, cy: np.ndarray, min_spacing_m: float) -> np.ndarray:
    keep = [0]
    lx, ly = cx[0], cy[0]
    for i in range(1, cx.size):
        if np.hypot(cx[i] - lx, cy[i] - ly) >= min_spacing_m:
            keep.append(i)
            lx, ly = cx[i], cy[i]
    return np.asarray(keep, dtype=np.int64)


__all__ = ["ArrayGeometry", "LgprMap", "TunnelLookup"]
