"""Topometric registration of the SD map to odometry and labelled lidar (thesis 3.3.3, Eq. 3.1-3.2).

The estimate (Eq. 3.1) x_t = argmin -ln P(x_t | Z^o_1:t, Z^L_1:t) is approximated, as in the
thesis, with the prior concentrated at the last estimate:

    P(x_t | ...) ~ P(Z^L_t | x_t) * P(x_t | x_{t-1}, Z^o_t)

    P(z_i | x_t) = sigma_i            if l_i = 1 (road)          (Eq. 3.2, linearised sigmoid)
                   1 - sigma_i        if l_i = 0 (off-road)
    sigma_i = 1 / (1 + exp(f_D - r_w)) ~ 1 - min(f_D / r_w, 1)

    P(x_t | x_{t-1}, Z^o_t) ~ exp(-||x_t - (x_{t-1} (+) Z^o_t)|| / b)

f_D is a lookup in the precomputed distance transform (RoadDistanceMap, 0.5 m cells); the scan
is subsampled to s points of which a share b_road are road-labelled (thesis s and b). To keep
ln P finite, each point likelihood is floored at ``p_floor`` (a segmentation-error rate: a
mislabelled point costs at most -ln p_floor). The pose norm weighs heading with ``heading_scale``
metres per radian (the thesis leaves the norm unspecified).

Search (ours; the thesis does not describe it): a coarse-to-fine grid over (dx, dy, dtheta)
around the odometry prediction, every level vectorised over all candidate poses and points, each
level centred on the previous best with a finer step; after ``recovery_after`` failures in a
row a wider first level is added and a larger correction accepted (re-acquisition). Faults: fewer than ``min_road_points``
road points (empty or all-off-road scan) -> coast on the odometry prediction; a best pose whose
road points mostly fall far from the map (``road_fit`` < ``min_road_fit``) or that jumps more
than ``max_correction`` from the prediction -> 'diverged', fall back to the prediction.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from src.estimators.road_distance_map import RoadDistanceMap
from src.estimators.se2 import compose


@dataclass
class RegistrationParams:
    r_w: float = 3.0                 # 3.3.3 r_w (ours: half of the 5-7 m roads of 3.3.3)
    s: int = 300                     # 3.3.3 s, points sampled per scan (ours)
    b_road: float = 0.5              # 3.3.3 b, share of road-labelled samples (ours)
    b_odom: float = 0.05             # 3.3.3 b, odometry scale factor (ours: per-update, in cost units)
    heading_scale: float = 10.0      # ours: metres per radian in ||x - x_pred||
    p_floor: float = 0.05            # ours: likelihood floor (segmentation error rate)
    levels: tuple = ((1.0, 0.02, 3), (0.5, 0.01, 2), (0.25, 0.005, 2))  # ours: (xy step m, theta step rad, half width)
    recovery_levels: tuple = ((2.0, 0.03, 5),)   # ours: wide first level after repeated failures
    min_road_points: int = 20        # ours
    min_road_fit: float = 0.5        # ours: share of road points within r_w of the map at the best pose
    max_correction: float = 4.0      # ours: metres (incl. heading_scale * dtheta) per update
    recovery_after: int = 10         # ours: failed updates in a row before the wide recovery search
    recovery_correction: float = 12.0  # ours: max_correction while recovering


@dataclass
class RegistrationResult:
    pose: np.ndarray                 # x_t in the map frame
    status: str                      # 'ok' | 'no_road_points' | 'diverged'
    cost: float = np.nan
    road_fit: float = np.nan


def scan_neg_log_likelihood(dist: np.ndarray, labels: np.ndarray, r_w: float, p_floor: float) -> np.ndarray:
    """-sum_i ln P(z_i | x) over the last axis of f_D values (Eq. 3.2 with the linearised sigmoid)."""
    sigma = 1.0 - np.minimum(dist / r_w, 1.0)
    p = np.where(labels, sigma, 1.0 - sigma)
    return -np.log(np.maximum(p, p_floor)).sum(axis=-1)


def _scan_cost_fast(dist: np.ndarray, labels: np.ndarray, r_w: float, p_floor: float) -> np.ndarray:
    """scan_neg_log_likelihood via a lookup table over f_D (same values at 1/64 of r_w resolution)."""
    table = _cost_table(r_w, p_floor)
    idx = np.minimum((dist * (64.0 / r_w)).astype(np.intp), 64)
    return table[labels.astype(np.intp), idx].sum(axis=-1)


_TABLES: dict = {}


def _cost_table(r_w: float, p_floor: float) -> np.ndarray:
    key = (r_w, p_floor)
    if key not in _TABLES:
        d = (np.arange(65) + 0.5) * r_w / 64.0            # bin centres; bin 64 is "beyond r_w"
        _TABLES[key] = np.stack([scan_neg_log_likelihood(d[:, None], np.zeros((65, 1), bool), r_w, p_floor),
                                 scan_neg_log_likelihood(d[:, None], np.ones((65, 1), bool), r_w, p_floor)])
    return _TABLES[key]


class TopometricRegistration:
    """Tracks the vehicle pose in the SD map frame from odometry increments and labelled scans."""

    def __init__(self, distance_map: RoadDistanceMap, x0, params: RegistrationParams | None = None, seed: int = 0):
        self.dmap = distance_map
        self.p = params or RegistrationParams()
        self.pose = np.asarray(x0, dtype=float).copy()
        self.rng = np.random.default_rng(seed)
        self.last = RegistrationResult(self.pose.copy(), "init")
        self.failures = 0                # consecutive updates that fell back to the prediction

    def predict(self, odom_delta) -> np.ndarray:
        """Dead-reckon with an odometry increment Z^o only (no scan): x_t = x_{t-1} (+) Z^o."""
        self.pose = compose(self.pose, odom_delta)
        return self.pose

    def subsample(self, points: np.ndarray, labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """s points of which a share b are road (3.3.3), fewer if the scan has fewer."""
        road = np.flatnonzero(labels)
        off = np.flatnonzero(~labels)
        n_road = min(len(road), int(round(self.p.s * self.p.b_road)))
        n_off = min(len(off), self.p.s - n_road)
        pick = np.concatenate([self.rng.choice(road, n_road, replace=False) if n_road else road[:0],
                               self.rng.choice(off, n_off, replace=False) if n_off else off[:0]])
        return points[pick], labels[pick]

    def update(self, odom_delta, points, labels) -> RegistrationResult:
        """One registration step. Never raises on sensor content; bad shapes raise ValueError."""
        pred = compose(self.pose, odom_delta)
        points = np.asarray(points, dtype=float).reshape(-1, 2) if np.size(points) else np.zeros((0, 2))
        labels = np.asarray(labels, dtype=bool).reshape(-1)
        if len(labels) != len(points):
            raise ValueError(f"registration: {len(points)} points but {len(labels)} labels")
        finite = np.all(np.isfinite(points), axis=1)
        points, labels = points[finite], labels[finite]
        if labels.sum() < self.p.min_road_points:
            self.pose = pred
            self.failures += 1
            self.last = RegistrationResult(pred.copy(), "no_road_points")
            return self.last
        pts, lab = self.subsample(points, labels)
        recovering = self.failures >= self.p.recovery_after
        levels = (self.p.recovery_levels + self.p.levels) if recovering else self.p.levels
        best, cost = self.search(pred, pts, lab, levels)
        d = best - pred
        jump = float(np.hypot(np.hypot(d[0], d[1]), self.p.heading_scale * d[2]))
        road_fit = float(np.mean(self._distances(best[None], pts[lab])[0] < self.p.r_w))
        limit = self.p.recovery_correction if recovering else self.p.max_correction
        if road_fit < self.p.min_road_fit or jump > limit:
            self.failures += 1
            self.pose = pred
            self.last = RegistrationResult(pred.copy(), "diverged", cost, road_fit)
            return self.last
        self.failures = 0
        self.pose = best
        self.last = RegistrationResult(best.copy(), "recovered" if recovering else "ok", cost, road_fit)
        return self.last

    def _distances(self, poses: np.ndarray, pts: np.ndarray) -> np.ndarray:
        c, s = np.cos(poses[:, 2:3]), np.sin(poses[:, 2:3])
        gx = poses[:, 0:1] + c * pts[None, :, 0] - s * pts[None, :, 1]
        gy = poses[:, 1:2] + s * pts[None, :, 0] + c * pts[None, :, 1]
        return self.dmap.lookup_xy(gx, gy)

    def cost(self, poses: np.ndarray, pred: np.ndarray, pts: np.ndarray, lab: np.ndarray) -> np.ndarray:
        """-ln P(Z^L | x) - ln P(x | x_{t-1}, Z^o) for candidate poses (m, 3)."""
        lidar = _scan_cost_fast(self._distances(poses, pts), lab[None, :], self.p.r_w, self.p.p_floor)
        d = poses - pred
        odom = np.sqrt(d[:, 0] ** 2 + d[:, 1] ** 2 + (self.p.heading_scale * d[:, 2]) ** 2) / self.p.b_odom
        return lidar + odom

    def search(self, pred: np.ndarray, pts: np.ndarray, lab: np.ndarray, levels=None) -> tuple[np.ndarray, float]:
        centre = pred.copy()
        best_cost = np.inf
        for step_xy, step_th, hw in (levels or self.p.levels):
            k = np.arange(-hw, hw + 1)
            dx, dy, dth = np.meshgrid(k * step_xy, k * step_xy, k * step_th, indexing="ij")
            cand = centre + np.stack([dx.ravel(), dy.ravel(), dth.ravel()], axis=1)
            costs = self.cost(cand, pred, pts, lab)
            i = int(np.argmin(costs))
            centre, best_cost = cand[i], float(costs[i])
        return centre, best_cost
