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
row a wider first level is added and a larger correction accepted (re-acquisition). Faults:
fewer than ``min_road_points`` road points (empty or all-off-road scan) -> coast on the odometry
prediction; a best pose whose road points mostly fall far from the map (``road_fit`` <
``min_road_fit``) or that jumps more than ``max_correction`` from the prediction -> 'diverged',
fall back to the prediction.

Along-road re-anchoring (ours; the thesis does not describe it): on a straight road the scan fixes
only the across-road offset and heading, so the along-road error grows with the encoder scale
error (1 % of 1 km = 10 m) until a junction comes into view, by then beyond the grid search and
``max_correction``. Every update therefore also evaluates the scan cost alone (no odometry prior)
on a 1-D family of poses shifted along the vehicle heading by up to ``along_range`` in
``along_step`` steps around the local result, with a larger subsample of ``along_points`` points
(with s = 300 the along-road minimum scatters by ~1 m) drawn from its own random stream. A shift
s* is a candidate when its cost undercuts the local pose's by more than ``along_gain`` per point
(structure along the road: a junction, a curve, a road end) and every shift farther than
``along_exclusion`` from s* is worse than the minimum by at least ``along_unique`` per point
(unambiguous: not a periodic street pattern, not a junction at the range edge that may as well be
out of view), and it lies at least ``along_exclusion`` inside the window (a minimum at the window's
edge is a monotone slope, e.g. a true road running on past the map's road end: jumping there
repeatedly walked the pose off the map). A featureless straight road gives a flat profile and never qualifies. A candidate
seen in ``along_confirm`` consecutive updates at the same shift (within ``along_agree`` m) is
refined with the normal grid centred on the shifted pose on the scan cost alone (the odometry
prior, centred on the stale prediction, would hold the 1 m-step estimate: along the road the scan
cost is shallow) and accepted, status 'reanchored', if the refined pose passes the road-fit test,
stays within ``along_range`` of the local pose and still undercuts its scan cost by ``along_gain``
per point. ``reanchors`` keeps
(pose before, pose after) of the last 1000 jumps.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from src.runtime.maplite.localization.road_distance_map import RoadDistanceMap
from src.geometry.se2 import compose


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
    along_range: float = 20.0        # ours: along-road re-anchoring: shifts up to +-this (m); 0 = off
    along_step: float = 1.0          # ours: shift step (m)
    along_points: int = 1000         # ours: scan points for the along-road profile and its refinement
    along_min_shift: float = 2.0     # ours: smaller shifts are left to the grid search
    along_gain: float = 0.05         # ours: required cost decrease per scan point over the local pose
    along_unique: float = 0.03       # ours: runner-up beyond along_exclusion: this much worse per point
    along_exclusion: float = 4.0     # ours: m around the minimum that belong to it
    along_confirm: int = 2           # ours: consecutive updates with the same candidate before the jump
    along_agree: float = 2.0         # ours: m within which consecutive candidates' shifts agree


@dataclass
class RegistrationResult:
    pose: np.ndarray                 # x_t in the map frame
    status: str                      # 'ok' | 'recovered' | 'reanchored' | 'no_road_points' | 'diverged'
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
        if self.p.along_range > 0 and (self.p.along_step <= 0 or self.p.along_points < 1 or self.p.along_confirm < 1):
            raise ValueError(f"registration params: along_step {self.p.along_step}, along_points {self.p.along_points}, "
                             f"along_confirm {self.p.along_confirm}; expected along_step > 0 m, along_points >= 1 and "
                             f"along_confirm >= 1 (or along_range 0 to switch re-anchoring off)")
        self.pose = np.asarray(x0, dtype=float).copy()
        self.rng = np.random.default_rng(seed)
        self.rng_along = np.random.default_rng([seed, 1])   # own stream: the s-point search draws as without it
        self.last = RegistrationResult(self.pose.copy(), "init")
        self.failures = 0                # consecutive updates that fell back to the prediction
        self._along_candidate = None     # (shift m, times seen in a row): centre moves with odometry, shift stays
        self.reanchors: deque = deque(maxlen=1000)   # (pose before, pose after) of accepted along-road jumps

    def predict(self, odom_delta) -> np.ndarray:
        """Dead-reckon with an odometry increment Z^o only (no scan): x_t = x_{t-1} (+) Z^o."""
        self.pose = compose(self.pose, odom_delta)
        return self.pose

    def subsample(self, points: np.ndarray, labels: np.ndarray, s: int | None = None,
                  rng: np.random.Generator | None = None) -> tuple[np.ndarray, np.ndarray]:
        """s points of which a share b are road (3.3.3), fewer if the scan has fewer."""
        s = self.p.s if s is None else s
        rng = self.rng if rng is None else rng
        road = np.flatnonzero(labels)
        off = np.flatnonzero(~labels)
        n_road = min(len(road), int(round(s * self.p.b_road)))
        n_off = min(len(off), s - n_road)
        pick = np.concatenate([rng.choice(road, n_road, replace=False) if n_road else road[:0],
                               rng.choice(off, n_off, replace=False) if n_off else off[:0]])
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
        ok = road_fit >= self.p.min_road_fit and jump <= limit
        local = best if ok else pred
        anchored = None
        if self.p.along_range > 0:
            anchored = self._reanchor(local, *self.subsample(points, labels, self.p.along_points, self.rng_along))
        if anchored is not None:
            self.failures = 0
            self.reanchors.append((local.copy(), anchored.copy()))
            self.pose = anchored
            self.last = RegistrationResult(anchored.copy(), "reanchored", cost, road_fit)
            return self.last
        if not ok:
            self.failures += 1
            self.pose = pred
            self.last = RegistrationResult(pred.copy(), "diverged", cost, road_fit)
            return self.last
        self.failures = 0
        self.pose = best
        self.last = RegistrationResult(best.copy(), "recovered" if recovering else "ok", cost, road_fit)
        return self.last

    def scan_cost(self, poses: np.ndarray, pts: np.ndarray, lab: np.ndarray) -> np.ndarray:
        """-ln P(Z^L | x) alone for candidate poses (m, 3)."""
        return _scan_cost_fast(self._distances(poses, pts), lab[None, :], self.p.r_w, self.p.p_floor)

    def along_profile(self, centre: np.ndarray, pts: np.ndarray, lab: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(shifts, scan costs) of ``centre`` moved along its heading by -along_range..along_range."""
        n = int(round(self.p.along_range / self.p.along_step))
        shifts = np.arange(-n, n + 1) * self.p.along_step
        poses = np.repeat(centre[None], len(shifts), axis=0)
        poses[:, 0] += shifts * np.cos(centre[2])
        poses[:, 1] += shifts * np.sin(centre[2])
        return shifts, self.scan_cost(poses, pts, lab)

    def _reanchor(self, centre: np.ndarray, pts: np.ndarray, lab: np.ndarray) -> np.ndarray | None:
        """The along-road re-anchored pose, or None (no clear, unambiguous, confirmed shift)."""
        p = self.p
        if p.along_range <= 0:
            return None
        shifts, c = self.along_profile(centre, pts, lab)
        n_pts = len(lab)
        i = int(np.argmin(c))
        c0 = float(c[len(c) // 2])
        far = np.abs(shifts - shifts[i]) > p.along_exclusion
        # a minimum within along_exclusion of the window's edge is a slope cut off by the window
        # (e.g. a true road running on past the map's road end), not a located feature
        clear = (p.along_min_shift <= abs(shifts[i]) <= p.along_range - p.along_exclusion
                 and c0 - c[i] > p.along_gain * n_pts
                 and (not far.any() or c[far].min() - c[i] > p.along_unique * n_pts))
        if not clear:
            self._along_candidate = None
            return None
        prev = self._along_candidate
        seen = prev[1] + 1 if prev is not None and abs(prev[0] - shifts[i]) < p.along_agree else 1
        self._along_candidate = (float(shifts[i]), seen)
        if seen < p.along_confirm:
            return None
        shifted = centre.copy()
        shifted[:2] += shifts[i] * np.array([np.cos(centre[2]), np.sin(centre[2])])
        refined, c_ref = self.search(shifted, pts, lab, prior=False)
        fit = float(np.mean(self._distances(refined[None], pts[lab])[0] < p.r_w))
        moved = float(np.hypot(*(refined[:2] - centre[:2])))
        if fit < p.min_road_fit or c0 - c_ref <= p.along_gain * n_pts or moved > p.along_range:
            return None
        self._along_candidate = None
        return refined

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

    def search(self, pred: np.ndarray, pts: np.ndarray, lab: np.ndarray, levels=None,
               prior: bool = True) -> tuple[np.ndarray, float]:
        """Coarse-to-fine grid around ``pred``; ``prior`` False: the scan cost alone (no odometry term)."""
        centre = pred.copy()
        best_cost = np.inf
        for step_xy, step_th, hw in (levels or self.p.levels):
            k = np.arange(-hw, hw + 1)
            dx, dy, dth = np.meshgrid(k * step_xy, k * step_xy, k * step_th, indexing="ij")
            cand = centre + np.stack([dx.ravel(), dy.ravel(), dth.ravel()], axis=1)
            costs = self.cost(cand, pred, pts, lab) if prior else self.scan_cost(cand, pts, lab)
            i = int(np.argmin(costs))
            centre, best_cost = cand[i], float(costs[i])
        return centre, best_cost
