"""The belief update's three bounded problems: knots, ports, corners (thesis 4.3.3, "Belief Update").

Each problem minimises, over its in-view parameters x (mu, sigma^2 = the previous belief),

    J(x) = sum_i w_mu[0] * d_i(x) / delta_max + sum_i w_mu[1] * rho((x_i - mu_i) / sigma_i) + ...

(the thesis's likelihood 1 - delta / delta_max and prior, weighted by W_mu, as a cost) with
L-BFGS-B within the frame's step bounds (``HDMapEstimator._bounds``). ``KnotProblem``: the
oriented boundary cost (a boundary only settles on an edge with the road on its inner side),
lane lines on their painted strip, a Huber prior, the second-difference smoothness of
consecutive knots and the width floor lb - rb >= min_width_m; analytic gradient.
``PortProblem``: the port lines on the intersection edge, analytic gradient in port_a / port_r /
port_l, central differences in port_d, batched over the ports. ``CornerProblem``: per-corner
shapes k of the rational Bezier corner curves against the road-region edge, separable, analytic
gradient. ``_solve`` rejects a non-finite result, one outside the bounds or one whose cost rose.
The derivation of each term and the measurements behind it: experiments/README.md, "HD map
estimator: design measurements".
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from scipy.optimize import minimize

from src.runtime.maplite2.hdmap.estimator.fields import EDGE, FieldGrid, FieldSampler
from src.runtime.maplite2.hdmap.estimator.params import HDMapEstimatorParams
from src.runtime.maplite2.hdmap.model import CORNER_K_MAX, LB, RB
from src.runtime.maplite2.hdmap.render import corner_control, corner_geometry

if TYPE_CHECKING:
    from src.runtime.maplite2.hdmap.estimator.estimator import HDMapEstimator

CORNER_SAMPLES = 9                   # ours: points of a corner's curve in its X(theta), at fixed Bezier t


def _solve(fun, x0: np.ndarray, lo: np.ndarray, hi: np.ndarray, params: HDMapEstimatorParams):
    """L-BFGS-B from x0 within [lo, hi]; (x, cost before, cost after, iterations, evaluations, why-rejected)."""
    c_before = float(fun(x0)[0])
    res = minimize(fun, x0, jac=True, method="L-BFGS-B", bounds=np.stack([lo, hi], axis=1),
                   options={"maxiter": params.max_iter, "ftol": params.ftol, "gtol": params.gtol})
    x = np.asarray(res.x, float)
    nit, nfev = int(getattr(res, "nit", 0)), int(getattr(res, "nfev", 0))
    if x.shape != x0.shape or not np.all(np.isfinite(x)):
        return x0, c_before, float("nan"), nit, nfev, "the optimiser returned a non-finite estimate"
    if np.any(x < lo - 1e-9) or np.any(x > hi + 1e-9):
        return x0, c_before, float("nan"), nit, nfev, "the optimiser left the step bounds"
    c_after = float(fun(x)[0])
    if not np.isfinite(c_after) or not np.isfinite(c_before):
        return x0, c_before, c_after, nit, nfev, f"non-finite cost ({c_before} -> {c_after})"
    if c_after > c_before + params.cost_tolerance * max(1.0, abs(c_before)):
        return x0, c_before, c_after, nit, nfev, f"the cost rose ({c_before:.6g} -> {c_after:.6g})"
    return x, c_before, c_after, nit, nfev, ""


class KnotProblem:
    """J over the in-view knot parameters, analytic gradient (module doc)."""

    def __init__(self, est: HDMapEstimator, sample: FieldSampler, knots, fid, base_px, dir_px):
        self.est, self.sample, p, m = est, sample, est.params, est.model
        self.knots, self.fid, self.base, self.dir = knots, fid, base_px, dir_px
        self.mu, self.var = m.mean[knots], m.var[knots]
        self.w_like = p.w_mu[0] / p.delta_max
        self.w_prior = p.w_mu[1]
        self.lo, self.hi = est._bounds(knots)
        # smoothness triples: all three in view (rendered by construction)
        self.w_smooth = p.w_smooth
        T = est._triples
        if self.w_smooth > 0 and T.size:
            pos = np.full(m.n_params, -1)
            pos[knots] = np.arange(knots.size)
            self.T_pos = pos[T[(pos[T] >= 0).all(axis=1)]]    # (T, 3) positions in x
        else:
            self.T_pos = np.zeros((0, 3), int)
        # rb / lb pairs of one cross-section, both in view: a soft floor on the road width (no fold)
        self.w_fold = p.w_fold
        key = m.p_edge[knots] * (1 << 20) + m.p_knot[knots]
        rb, lb = np.flatnonzero(m.ptype[knots] == RB), np.flatnonzero(m.ptype[knots] == LB)
        _, ia, ib = np.intersect1d(key[rb], key[lb], return_indices=True)
        self.fold_rb, self.fold_lb = rb[ia], lb[ib]
        self._profiles()

    def _profiles(self) -> None:
        """The oriented boundary cost of every rb / lb knot along its normal over [lo, hi] (module doc):
        slope sign * clip(E, -tau, tau) / tau at ``edge_step_m`` spacing, integrated (trapezoid), so
        the cost is its exact integral (piecewise quadratic) and the gradient the interpolated slope."""
        p, m = self.est.params, self.est.model
        self.bnd = np.flatnonzero(self.fid == EDGE)
        self.lin = np.flatnonzero(self.fid != EDGE)
        lo, hi = self.lo[self.bnd], self.hi[self.bnd]
        J = max(int(np.ceil(np.max(hi - lo, initial=0.0) / p.edge_step_m)), 1)
        self.p_lo, self.p_h, self.p_J = lo, (hi - lo) / J, J
        u = lo[:, None] + self.p_h[:, None] * np.arange(J + 1)[None]                  # (B, J + 1)
        cr = self.base[self.bnd, None, :] + u[..., None] * self.dir[self.bnd, None, :]
        val, _, _ = self.sample(np.full(u.shape, EDGE), cr)
        sign = np.where(m.ptype[self.knots[self.bnd]] == LB, -1.0, 1.0)[:, None]
        slope = np.where(np.isfinite(val), sign * np.clip(val, -p.edge_tau_m, p.edge_tau_m) / p.edge_tau_m, 0.0)
        C = np.concatenate([np.zeros((len(lo), 1)),
                            np.cumsum(0.5 * self.p_h[:, None] * (slope[:, 1:] + slope[:, :-1]), axis=1)], axis=1)
        self.p_slope, self.p_C = slope, C - C.min(axis=1, keepdims=True)

    def _boundary(self, xb: np.ndarray):
        """Oriented cost and its gradient of the boundary knots at offsets ``xb``."""
        h = np.where(self.p_h > 0, self.p_h, 1.0)
        j = np.clip(np.floor((xb - self.p_lo) / h), 0, self.p_J - 1).astype(int)
        f = np.where(self.p_h > 0, xb - (self.p_lo + j * self.p_h), 0.0)
        r = np.arange(len(xb))
        s0, s1, c0 = self.p_slope[r, j], self.p_slope[r, j + 1], self.p_C[r, j]
        ds = (s1 - s0) / h
        return c0 + f * (s0 + 0.5 * f * ds), s0 + f * ds

    def __call__(self, x: np.ndarray):
        e = x - self.mu
        c = self.est.params.prior_huber_sigmas
        if c > 0:
            sd = np.sqrt(self.var)
            z = e / sd
            big = np.abs(z) > c
            cost = self.w_prior * np.sum(np.where(big, c * np.abs(z) - 0.5 * c * c, 0.5 * z * z))
            grad = self.w_prior * np.where(big, c * np.sign(z), z) / sd
        else:
            cost = 0.5 * self.w_prior * np.sum(e * e / self.var)
            grad = self.w_prior * e / self.var
        if self.bnd.size:
            cb, gb = self._boundary(x[self.bnd])
            cost += self.w_like * cb.sum()
            grad[self.bnd] += self.w_like * gb
        if self.lin.size:
            li = self.lin
            cr = self.base[li] + x[li, None] * self.dir[li]
            val, dc, dr = self.sample(self.fid[li], cr)
            d, gc, gr = self.est._dist(self.fid[li], val, dc, dr, smooth=True)
            cost += self.w_like * d.sum()
            grad[li] += self.w_like * (gc * self.dir[li, 0] + gr * self.dir[li, 1])
        if self.w_fold > 0 and self.fold_rb.size:
            short = np.maximum(self.est.params.min_width_m - (x[self.fold_lb] - x[self.fold_rb]), 0.0)
            cost += self.w_fold * np.sum(short * short)
            np.add.at(grad, self.fold_rb, 2.0 * self.w_fold * short)
            np.add.at(grad, self.fold_lb, -2.0 * self.w_fold * short)
        if self.T_pos.size:
            z = x[self.T_pos]
            s2 = z[:, 0] - 2.0 * z[:, 1] + z[:, 2]
            cost += self.w_smooth * np.sum(s2 * s2)
            g = (2.0 * self.w_smooth * s2)[:, None] * np.array([1.0, -2.0, 1.0])
            grad = grad + np.bincount(self.T_pos.ravel(), g.ravel(), minlength=x.size)
        return float(cost), grad

    def delta(self, x: np.ndarray) -> np.ndarray:
        val, dc, dr = self.sample(self.fid, self.base + x[:, None] * self.dir)
        return self.est._dist(self.fid, val, dc, dr, smooth=False)[0]

    def solve(self):
        return _solve(self, self.mu.copy(), self.lo, self.hi, self.est.params)


class PortProblem:
    """J over the in-view ports' (d, a, r, l): analytic gradient in a, r, l (a port point is
    centre + c * direction, c linear in r and l), central finite differences in d (the centre and
    the direction follow the SD polyline), batched over the ports (module doc)."""

    def __init__(self, est: HDMapEstimator, sample: FieldSampler, grid: FieldGrid, ports, pidx):
        self.est, self.sample, self.grid, p, m = est, sample, grid, est.params, est.model
        self.ports, self.pidx = ports, pidx
        self.mu, self.var = m.mean[pidx], m.var[pidx]             # (n, 4)
        self.lo, self.hi = (b.reshape(pidx.shape) for b in est._bounds(pidx.ravel()))
        self.w_like = p.w_mu[0] / p.delta_max
        self.w_prior = p.w_mu[1]
        self.h = p.fd_step_m
        self.offsets = np.zeros((3, 4))
        self.offsets[1, 0], self.offsets[2, 0] = self.h, -self.h
        self.fid, owner, self.take = est._port_fields()
        # (points, 4): weight of each sampled point in each parameter's mean distance
        onehot = (owner[:, None] == np.arange(4)[None]).astype(float)
        self.share = onehot / onehot.sum(axis=0, keepdims=True)
        self.weight = self.share.sum(axis=1)                       # each point's weight in the port's sum
        self.coef_r, self.coef_l = est._coef_r[self.take], est._coef_l[self.take]

    def _eval(self, values: np.ndarray, smooth: bool):
        """(n, V, 4) -> per parameter distances (n, V, 4), and the points' distance gradients in the
        map frame (n, V, points, 2), the centres' line directions (n, V, 2)."""
        centre, direction = self.est.port_frame(self.ports, values)
        c = values[..., 2:3] * self.coef_r + values[..., 3:4] * self.coef_l          # (n, V, points)
        pts = centre[..., None, :] + c[..., None] * direction[..., None, :]
        cr = self.grid.pixels(pts.reshape(-1, 2)).reshape(pts.shape)
        fid = np.broadcast_to(self.fid, pts.shape[:3])
        val, dc, dr = self.sample(fid, cr)
        d, gc, gr = self.est._dist(fid, val, dc, dr, smooth=smooth)
        g_xy = np.stack([gc, gr], axis=-1) @ self.grid.A                           # d dist / d map xy
        return d @ self.share, g_xy, direction, c

    def __call__(self, xf: np.ndarray):
        x = xf.reshape(self.mu.shape)
        dpar, g_xy, direction, c = self._eval(x[:, None, :] + self.offsets[None], smooth=True)
        total = dpar.sum(axis=-1)                                                    # (n, 3)
        e = x - self.mu
        cost = self.w_like * total[:, 0].sum() + 0.5 * self.w_prior * np.sum(e * e / self.var)
        g0, u0 = g_xy[:, 0], direction[:, 0]                                         # (n, P, 2), (n, 2)
        along = np.einsum("npk,nk->np", g0, u0) * self.weight                         # d / d(c), per point
        across = np.einsum("npk,nk->np", g0, np.stack([-u0[:, 1], u0[:, 0]], axis=-1)) * self.weight
        g_like = np.stack([(total[:, 1] - total[:, 2]) / (2.0 * self.h),
                           (across * c[:, 0]).sum(axis=1),
                           (along * self.coef_r).sum(axis=1),
                           (along * self.coef_l).sum(axis=1)], axis=1)
        grad = self.w_like * g_like + self.w_prior * e / self.var
        return float(cost), grad.ravel()

    def delta(self, x: np.ndarray) -> np.ndarray:
        """(n, 4): delta of each port parameter."""
        return self._eval(x.reshape(self.mu.shape)[:, None, :], smooth=False)[0][:, 0]

    def solve(self):
        x, cb, ca, nit, nfev, why = _solve(self, self.mu.ravel().copy(), self.lo.ravel(), self.hi.ravel(),
                                           self.est.params)
        return x.reshape(self.mu.shape), cb, ca, nit, nfev, why


class CornerProblem:
    """J over the in-view corner shapes k (module doc): separable, analytic gradient."""

    def __init__(self, est: HDMapEstimator, sample: FieldSampler, grid: FieldGrid, idx, sin_half, p0, v, p1):
        self.est, self.sample, self.grid, p, m = est, sample, grid, est.params, est.model
        self.idx, self.sin_half = idx, sin_half                   # (n,), (n,)
        self.p0, self.v, self.p1 = p0[:, None], v[:, None], p1[:, None]   # (n, 1, 2)
        self.t = np.linspace(0.0, 1.0, CORNER_SAMPLES + 2)[1:-1][None, :, None]   # (1, T, 1)
        self.mu, self.var = m.mean[idx], m.var[idx]
        self.lo, self.hi = est._bounds(idx)
        self.w_like = p.w_mu[0] * p.w_corner / p.delta_max    # each curve point one term, as a knot's point
        self.w_prior = p.w_mu[1]

    @classmethod
    def in_view(cls, est: HDMapEstimator, sample: FieldSampler, grid: FieldGrid, theta: np.ndarray, margin_px: float):
        """The problem of the corners in view at ``theta`` (src.runtime.maplite2.hdmap.estimator.estimator's
        module doc), or None."""
        m = est.model
        g = m.port_geometry(theta)
        h, w = grid.shape
        rows = []
        for c in m.corners:
            mid = grid.pixels(0.5 * (g["left"][c.left_of] + g["right"][c.right_of])[None])[0]
            if not (0 <= mid[0] <= w - 1 and 0 <= mid[1] <= h - 1):
                continue
            p0, u0, p1, u1 = corner_geometry(m, theta, c, g)
            ctl = corner_control(p0, u0, p1, u1)
            if ctl is not None:
                rows.append((c.param, ctl[1], p0, ctl[0], p1))
        if not rows:
            return None
        idx, sh, p0, v, p1 = (np.array(col) for col in zip(*rows))
        prob = cls(est, sample, grid, idx.astype(int), sh.astype(float), p0, v, p1)
        val, _, _ = sample(np.full((len(idx), CORNER_SAMPLES), EDGE), grid.pixels(prob.points(prob.mu)[0]),
                           margin_px)
        ok = np.isfinite(val).all(axis=1)
        if not ok.any():
            return None
        return cls(est, sample, grid, idx[ok].astype(int), sh[ok].astype(float), p0[ok], v[ok], p1[ok])

    def points(self, x: np.ndarray):
        """Curve points (n, T, 2) at shapes ``x`` (n,) and their derivatives in k (n, T, 2)."""
        wt = (np.clip(x, 0.0, CORNER_K_MAX) * self.sin_half)[:, None, None]
        t = self.t
        b0, b1, b2 = (1 - t) ** 2, 2 * wt * t * (1 - t), t ** 2
        S = b0 + b1 + b2
        B = (b0 * self.p0 + b1 * self.v + b2 * self.p1) / S
        dB = self.sin_half[:, None, None] * 2 * t * (1 - t) * (self.v - B) / S
        return B, dB

    def _eval(self, x: np.ndarray, smooth: bool):
        B, dB = self.points(x)
        fid = np.full(B.shape[:2], EDGE)
        val, dc, dr = self.sample(fid, self.grid.pixels(B.reshape(-1, 2)).reshape(B.shape))
        d, gc, gr = self.est._dist(fid, val, dc, dr, smooth=smooth)
        g_xy = np.stack([gc, gr], axis=-1) @ self.grid.A
        return d, np.einsum("ntk,ntk->n", g_xy, dB)

    def __call__(self, x: np.ndarray):
        d, g = self._eval(x, smooth=True)
        e = x - self.mu
        cost = self.w_like * d.sum() + 0.5 * self.w_prior * np.sum(e * e / self.var)
        return float(cost), self.w_like * g + self.w_prior * e / self.var

    def delta(self, x: np.ndarray) -> np.ndarray:
        return self._eval(x, smooth=False)[0].mean(axis=1)

    def solve(self):
        return _solve(self, self.mu.copy(), self.lo, self.hi, self.est.params)
