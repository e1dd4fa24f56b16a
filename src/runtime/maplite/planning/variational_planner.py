"""Variational trajectory planner on the road segmentation (thesis 3.3.5).

Stage 1, local goal point: the reference path r from the route planner (vehicle frame) is clipped
to the sensor range X; with r_n its last point,

    x_g = argmin_{x in X} J(x) W_g^T,     J(x) = [d(x), d_e(x, r_n)]

over the cells of a local grid, d the signed distance to the road's free space (negative inside
the road, from the labelled lidar points), d_e the Euclidean distance.

Stage 2, trajectory: a clamped cubic B-spline sigma from the vehicle (heading kept by the second
control point on the x axis) to x_g; its free control points minimise [J_d, J_l, J_kappa] W_q^T
with scipy.optimize (L-BFGS-B), where over k samples q_i of the spline

    J_d = 1/k sum d_c(q_i)^2        J_l = sum |q_i - q_{i-1}| / |x_g - x_0|
    J_kappa = max |sigma' x sigma''| / |sigma'|^3

The thesis's roads are single-lane and the cost "prioritised driving down the centre"; a signed
distance squared would instead be zero on the road edge, so J_d uses d_c(x) = max(d(x) + r_c, 0)
(ours): zero for points at least r_c inside the road, quadratic towards and beyond its edge.
W_q = (8, 0.2, 0.5) (ours) weighs J_d well above J_kappa: with (2, 0.2, 1) the spline traded
clearance for curvature and cut sharp junction corners to within 0.1-0.3 m of the road's inner
edge (road departures in the closed-loop runs, 3.4.4); J_d is a mean over k samples, so a few samples near the corner
weigh little unless W_q's first entry is large.

Road free space (ours): road/off-road point counts are histogrammed on the grid and smoothed; a
cell is road where the smoothed road count exceeds the off-road count. Only road components that
come within ``reach_radius`` of the vehicle are kept: where returns are sparse, a few false-positive
road labels make islands of "road" off the road, and a far-off reference (the map misplaced) would
otherwise put the goal point on one. With too few road points
the planner returns None (the stack then follows the reference and slows down).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import BSpline
from scipy.ndimage import distance_transform_edt, gaussian_filter, label
from scipy.optimize import minimize

from src.geometry.polyline import arc_length, point_at


@dataclass
class VariationalParams:
    sensor_range: float = 30.0     # 3.3.5 X: sensor range the reference is clipped to (ours: 30 m)
    goal_range: float = 22.0       # ours: r_n at most this far
    cell: float = 0.5              # ours: local grid cell
    w_g: tuple = (1.0, 0.5)        # 3.3.5 W_g for [d, d_e] (ours: values not given)
    w_q: tuple = (8.0, 0.2, 0.5)   # 3.3.5 W_q for [J_d, J_l, J_kappa] (ours; J_d heavy so a junction corner is not cut)
    r_c: float = 2.0               # ours: clearance from the road edge that costs nothing in J_d
    n_ctrl: int = 6                # ours: B-spline control points (first two and last fixed)
    k: int = 24                    # ours: spline samples in the costs
    smooth_cells: float = 1.5      # ours: smoothing of the point counts (cells)
    reach_radius: float = 4.5      # ours: road components must come this close to the vehicle (lidar min range 2.5 m + 2 m)
    min_road_points: int = 30      # ours
    max_iter: int = 20             # ours: L-BFGS-B iterations (budget: <= 50 ms per plan)
    max_fun: int = 40              # ours: cost evaluations


@dataclass
class Plan:
    path: np.ndarray               # (k_dense, 2) vehicle frame
    goal: np.ndarray
    cost: float
    terms: tuple


class RoadGrid:
    """Signed distance to the road free space on a vehicle-frame grid, with bilinear lookup."""

    def __init__(self, points: np.ndarray, labels: np.ndarray, p: VariationalParams):
        R = p.sensor_range
        self.cell = p.cell
        self.lo = np.array([-R, -R])
        n = int(round(2 * R / p.cell))
        self.n = n
        edges = np.linspace(-R, R, n + 1)
        road, _, _ = np.histogram2d(points[labels, 1], points[labels, 0], bins=[edges, edges])
        off, _, _ = np.histogram2d(points[~labels, 1], points[~labels, 0], bins=[edges, edges])
        road = gaussian_filter(road, p.smooth_cells)
        off = gaussian_filter(off, p.smooth_cells)
        self.road = self._reachable(road > np.maximum(off, 1e-3), p.reach_radius)
        inside = distance_transform_edt(self.road) * p.cell
        outside = distance_transform_edt(~self.road) * p.cell
        self.sdf = (outside - inside).astype(float)      # rows = y, cols = x

    def _reachable(self, road: np.ndarray, radius: float) -> np.ndarray:
        """The road components within ``radius`` of the vehicle (else the nearest one)."""
        comp, n = label(road, structure=np.ones((3, 3)))
        if n <= 1:
            return road
        c = self.lo[0] + (np.arange(self.n) + 0.5) * self.cell
        r = np.hypot(c[None, :], c[:, None])                 # rows = y, cols = x
        near = np.full(n + 1, np.inf)
        np.minimum.at(near, comp[road], r[road])
        keep = near <= radius
        keep[0] = False
        if not keep.any():
            keep[int(np.argmin(near[1:])) + 1] = True
        return keep[comp]

    def lookup(self, pts: np.ndarray) -> np.ndarray:
        f = (pts - self.lo) / self.cell - 0.5
        f = np.clip(f, 0, self.n - 1.001)
        i0 = np.floor(f).astype(int)
        t = f - i0
        c0, r0 = i0[:, 0], i0[:, 1]
        s = self.sdf
        a = s[r0, c0] * (1 - t[:, 0]) + s[r0, c0 + 1] * t[:, 0]
        b = s[r0 + 1, c0] * (1 - t[:, 0]) + s[r0 + 1, c0 + 1] * t[:, 0]
        return a * (1 - t[:, 1]) + b * t[:, 1]

    def cell_centres(self) -> np.ndarray:
        c = self.lo[0] + (np.arange(self.n) + 0.5) * self.cell
        X, Y = np.meshgrid(c, c)
        return np.stack([X.ravel(), Y.ravel()], axis=1)


def clip_reference(ref: np.ndarray, max_range: float) -> np.ndarray:
    """The reference from its point nearest the vehicle forward, until it leaves ``max_range``.

    A reference that lies wholly outside the range (the map far off, e.g. with registration
    disabled) still gives a direction: its point ``max_range`` of arc beyond the nearest one,
    pulled onto the range circle, becomes r_n, so the goal point stays on the perceived road
    in the route's direction instead of the planner giving up.
    """
    if ref is None or len(ref) < 2:
        return np.zeros((0, 2))
    r = np.linalg.norm(ref, axis=1)
    i0 = int(np.argmin(r))
    if r[i0] > max_range:
        s = arc_length(ref[i0:])
        j = i0 + min(int(np.searchsorted(s, max_range)), len(s) - 1)
        far = ref[j] * (max_range / max(r[j], 1e-9))
        near = ref[i0] * (max_range / r[i0])
        return np.array([near, far]) if np.linalg.norm(far - near) > 1e-6 else np.zeros((0, 2))
    out = [ref[i0]]
    for q in ref[i0 + 1:]:
        if np.linalg.norm(q) > max_range:
            break
        out.append(q)
    return np.array(out)


class VariationalPlanner:
    def __init__(self, params: VariationalParams | None = None):
        self.p = params or VariationalParams()
        n, k = self.p.n_ctrl, self.p.k
        deg = 3
        knots = np.concatenate([np.zeros(deg), np.linspace(0, 1, n - deg + 1), np.ones(deg)])
        u = np.linspace(0, 1, k)
        self.B = np.zeros((3, k, n))             # basis, first and second derivative
        for j in range(n):
            c = np.zeros(n)
            c[j] = 1.0
            spl = BSpline(knots, c, deg)
            self.B[0, :, j] = spl(u)
            self.B[1, :, j] = spl.derivative(1)(u)
            self.B[2, :, j] = spl.derivative(2)(u)
        self.u_dense = np.linspace(0, 1, 60)
        self.B_dense = np.stack([BSpline(knots, np.eye(n)[j], deg)(self.u_dense) for j in range(n)], axis=1)

    def goal_point(self, grid: RoadGrid, ref: np.ndarray) -> np.ndarray:
        """Stage 1: x_g = argmin [d(x), d_e(x, r_n)] W_g^T over cells within range, ahead of the rear axle."""
        r_n = ref[-1]
        cells = grid.cell_centres()
        keep = (np.linalg.norm(cells, axis=1) <= self.p.sensor_range) & (cells[:, 0] > 2.0)
        cells = cells[keep]
        d = grid.sdf.ravel()[keep]
        J = self.p.w_g[0] * d + self.p.w_g[1] * np.linalg.norm(cells - r_n, axis=1)
        return cells[int(np.argmin(J))]

    def _costs(self, free: np.ndarray, fixed_head: np.ndarray, goal: np.ndarray, grid: RoadGrid) -> np.ndarray:
        """[J_d, J_l, J_kappa] for a batch of free control-point vectors (b, 2m) -> (b, 3)."""
        free = np.atleast_2d(free)
        b = len(free)
        P = np.concatenate([np.broadcast_to(fixed_head, (b, 2, 2)), free.reshape(b, -1, 2),
                            np.broadcast_to(goal, (b, 1, 2))], axis=1)
        q, d1, d2 = (np.einsum("kn,bnc->bkc", self.B[i], P) for i in range(3))
        dc = np.maximum(grid.lookup(q.reshape(-1, 2)).reshape(b, -1) + self.p.r_c, 0.0)
        J_d = np.mean(dc ** 2, axis=1)
        J_l = np.sum(np.linalg.norm(np.diff(q, axis=1), axis=2), axis=1) / max(np.linalg.norm(goal), 1e-3)
        cross = np.abs(d1[..., 0] * d2[..., 1] - d1[..., 1] * d2[..., 0])
        J_k = np.max(cross / np.maximum(np.linalg.norm(d1, axis=2) ** 3, 1e-9), axis=1)
        return np.stack([J_d, J_l, J_k], axis=1)

    def _fun_grad(self, z, head, goal, grid, w, h=1e-3):
        """Weighted cost and its central-difference gradient, all 2m+1 evaluations in one batch."""
        m = len(z)
        Z = np.vstack([z, z + h * np.eye(m), z - h * np.eye(m)])
        J = self._costs(Z, head, goal, grid) @ w
        return float(J[0]), (J[1:m + 1] - J[m + 1:]) / (2 * h)

    def plan(self, points: np.ndarray, labels: np.ndarray, reference: np.ndarray) -> Plan | None:
        """Plan in the vehicle frame; None when the scan shows too little road, there is no (finite) reference,
        or the optimum is not finite."""
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        labels = np.asarray(labels, dtype=bool).reshape(-1)
        if len(labels) != len(points):
            return None
        finite = np.all(np.isfinite(points), axis=1)     # ours: non-finite scan points are no points
        points, labels = points[finite], labels[finite]
        reference = np.asarray(reference, dtype=float).reshape(-1, 2)
        if not np.all(np.isfinite(reference)):
            return None                                  # ours: no reference to plan along
        ref = clip_reference(reference, self.p.goal_range)
        if labels.sum() < self.p.min_road_points or len(ref) < 2:
            return None
        grid = RoadGrid(points, labels, self.p)
        goal = self.goal_point(grid, ref)
        n = self.p.n_ctrl
        gd = float(np.linalg.norm(goal))
        head = np.array([[0.0, 0.0], [gd / (n - 1), 0.0]])
        # initial guess: interior control points on the reference (its shape carries the turn)
        s_ref = arc_length(ref)
        frac = np.linspace(0, 1, n)[2:-1]
        init = point_at(ref, s_ref, frac * s_ref[-1])
        w = np.asarray(self.p.w_q, dtype=float)
        res = minimize(self._fun_grad, init.ravel(), args=(head, goal, grid, w), jac=True, method="L-BFGS-B",
                       options={"maxiter": self.p.max_iter, "maxfun": self.p.max_fun, "ftol": 1e-5})
        z = res.x if np.all(np.isfinite(res.x)) else init.ravel()
        P = np.vstack([head, z.reshape(-1, 2), goal])
        terms = self._costs(z, head, goal, grid)[0]
        if not (np.all(np.isfinite(P)) and np.all(np.isfinite(terms))):
            return None
        return Plan(self.B_dense @ P, goal, float(terms @ w), tuple(float(t) for t in terms))
