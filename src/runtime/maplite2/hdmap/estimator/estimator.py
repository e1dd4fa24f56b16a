"""The online structured HD map estimator: the MapLite 2.0 belief update (thesis 4.3.3, "Belief Update").

Per frame, the distance transforms of the segmented BEV (thesis 4.3.2) update the HD map model's
Gaussian belief N(mu, Sigma) (src.runtime.maplite2.hdmap.model, one flat ``mean`` / ``var``).

Theta_t (in view): a knot parameter while it is rendered (between its edge's ports at the current
mean) and its point lies inside the grid, ``view_margin_m`` from its border, where the frame has
data; a port (its four parameters together) when every point of its line does; a corner shape
(per-corner models) when its curve is not a chord and every point of it does. Every other
parameter keeps its mean and variance bit for bit.

Mean update: the knot and port problems (src.runtime.maplite2.hdmap.estimator.problems), then the
corners at the frame's new knots and ports. Each parameter moves at most
min(max_step_sigmas * sigma, max_step_m / max_step_rad) per frame and stays physical
(``_bounds``). Variance update (the thesis's W_Sigma, ours in form): with L_i = 1 - delta_i /
delta_max at the new mean, sigma_t^2 = sigma_{t-1}^2 (1 - w_sigma L_i), floored at
``var_floor_m2`` / ``var_floor_rad2``. ``update`` never raises: a bad frame, no parameter in view
or a rejected solve gives ``UpdateReport.ok = False`` and keeps the previous estimate.
numpy, scipy and OpenCV; no torch.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from src.geometry.polyline import chord_window, point_at, rot90, unit
from src.runtime.maplite2.hdmap.estimator.fields import EDGE, INTER, LINES, FieldGrid, FieldSampler, check_frame
from src.runtime.maplite2.hdmap.estimator.params import HDMapEstimatorParams, load_estimator_params
from src.runtime.maplite2.hdmap.estimator.problems import CornerProblem, KnotProblem, PortProblem
from src.runtime.maplite2.hdmap.model import (
    CORNER,
    CORNER_K_MAX,
    LINE,
    PORT_A,
    PORT_D,
    PORT_L,
    PORT_R,
    TANGENT_HALF_M,
    HDMapModel,
)


@dataclass
class UpdateReport:
    ok: bool
    n_in_view: int
    message: str
    cost_before: float = float("nan")
    cost_after: float = float("nan")
    seconds: float = 0.0                    # wall time of the update
    cpu_seconds: float = 0.0                # process CPU time of the update
    n_knots: int = 0                        # in-view knot parameters
    n_ports: int = 0                        # in-view ports (4 parameters each)
    n_corners: int = 0                      # in-view corner shapes (per-corner models)
    iterations: int = 0                     # L-BFGS-B iterations, knots + ports
    evaluations: int = 0                    # cost evaluations, knots + ports
    delta_before: float = float("nan")      # mean delta of the in-view parameters at the previous mean (m)
    delta_after: float = float("nan")       # ... and at the new one
    in_view: np.ndarray = field(default_factory=lambda: np.zeros(0, int), repr=False)   # indices of Theta_t


class _PortFrames:
    """Every port's SD edge polyline, concatenated, so that the port centre and outward tangent of
    many ports evaluate in one np.interp (the exact math of PolylineFrame.point / tangent)."""

    def __init__(self, model: HDMapModel):
        xs, pts, off, length, sign = [], [], [], [], []
        o = 0.0
        for p in model.ports:
            fr = model.frames[p.edge]
            xs.append(fr.cum + o)
            pts.append(fr.p)
            off.append(o)
            length.append(fr.length)
            sign.append(1.0 if p.end == 0 else -1.0)
            o += fr.length + 10.0                      # a gap keeps each port's lookups on its own edge
        self.xp = np.concatenate(xs) if xs else np.zeros(0)
        self.pts = np.concatenate(pts) if pts else np.zeros((0, 2))
        self.off, self.length, self.sign = np.array(off), np.array(length), np.array(sign)

    def _point(self, ports, s):
        g = self.off[ports][:, None] + np.clip(s, 0.0, self.length[ports][:, None])
        return point_at(self.pts, self.xp, g)

    def centre_tangent(self, ports: np.ndarray, d: np.ndarray):
        """ports (n,), d (n, V) distances from the node -> centres (n, V, 2), outward unit tangents (n, V, 2)."""
        L = self.length[ports][:, None]
        sign = self.sign[ports][:, None]
        s = np.where(sign > 0, d, L - d)
        a, b = chord_window(s, TANGENT_HALF_M, L)
        t = unit(self._point(ports, b) - self._point(ports, a))
        return self._point(ports, s), t * sign[..., None]


class HDMapEstimator:
    """Recursive MAP estimate of an HD map model's parameters from per-frame distance transforms.

    ``model`` is the current posterior (a copy of the prior passed in, same structure; the caller's
    model is never modified). ``update`` never raises (see the module doc)."""

    def __init__(self, model: HDMapModel, params: HDMapEstimatorParams | None = None):
        if not isinstance(model, HDMapModel):
            raise TypeError(f"model: {type(model).__name__}; expected an HDMapModel (e.g. MapLitePrior.model_for)")
        self.params = load_estimator_params(params)
        self.model = model.copy_values(model.mean, model.var)
        m = self.model
        self._is_angle = m.ptype == PORT_A
        self._edge_len = np.array([m.frames[e].length if e >= 0 else np.inf for e in m.p_edge])
        self._triples = self._series_triples()
        self._ports = _PortFrames(self.model)
        # a port point = centre + (r * coef_r + l * coef_l) * direction, per point of port_points
        u = np.linspace(0.0, 1.0, self.params.port_samples)
        self._coef_r = np.concatenate([u - 1.0, [0.0, -1.0, 0.0]])
        self._coef_l = np.concatenate([u, [0.0, 0.0, 1.0]])

    # ---- structure (fixed) ---------------------------------------------------------------------
    def _series_triples(self) -> np.ndarray:
        """(T, 3) flat indices of consecutive knot triples of the same boundary / line of one edge."""
        out = []
        for ek in self.model.edges.values():
            series = [ek.rb, ek.lb] + [ek.lines[:, j] for j in range(ek.n_lines)]
            for s in series:
                if len(s) >= 3:
                    out.append(np.stack([s[:-2], s[1:-1], s[2:]], axis=1))
        return np.concatenate(out).astype(int) if out else np.zeros((0, 3), int)

    def _rendered_knots(self, theta: np.ndarray) -> np.ndarray:
        """(P,) bool: knot parameters the renderer draws at ``theta`` (between the edge's ports)."""
        m = self.model
        keep = np.zeros(m.n_params, bool)
        tol = 1e-6
        for eid, ek in m.edges.items():
            L = m.frames[eid].length
            has_u, has_v = ek.ports[0] >= 0, ek.ports[1] >= 0
            s0 = theta[m.ports[ek.ports[0]].params[0]] if has_u else 0.0
            s1 = L - theta[m.ports[ek.ports[1]].params[0]] if has_v else L
            inner = (ek.s > s0 + tol if has_u else ek.s >= s0) & (ek.s < s1 - tol if has_v else ek.s <= s1)
            k = np.flatnonzero(inner)
            keep[ek.rb[k]] = keep[ek.lb[k]] = True
            if ek.n_lines:
                keep[ek.lines[k].ravel()] = True
        return keep

    # ---- geometry of ports (a subset, batched over variants) -----------------------------------
    def port_frame(self, ports: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Port centres and unit line directions (towards the left end), (n, V, 2) each, for ``values``
        (n, V, 4) = (d, a, r, l) variants (HDMapModel.port_geometry's math, vectorised over ports)."""
        centre, t_out = self._ports.centre_tangent(np.asarray(ports, int), values[..., 0])
        a = values[..., 1]
        n_left = rot90(t_out)
        n_fwd = rot90(n_left)
        return centre, np.cos(a)[..., None] * n_left + np.sin(a)[..., None] * n_fwd

    def port_points(self, ports: np.ndarray, values: np.ndarray) -> np.ndarray:
        """X(theta) of ports: ``values`` (n, V, 4) -> (n, V, K + 3, 2) map points: K samples right -> left
        along the port line (port_a), then its centre (port_d), right end (port_r) and left end (port_l)."""
        centre, direction = self.port_frame(ports, values)
        c = values[..., 2:3] * self._coef_r + values[..., 3:4] * self._coef_l    # (n, V, K + 3)
        return centre[..., None, :] + c[..., None] * direction[..., None, :]

    def _port_fields(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Field of each sampled port point (samples, centre, right and left end twice: intersection
        edge and road-region edge) and the parameter (0 d, 1 a, 2 r, 3 l) each point scores."""
        K = self.params.port_samples
        fid = np.array([INTER] * K + [INTER, INTER, INTER, EDGE, EDGE])
        owner = np.array([1] * K + [0, 2, 3, 2, 3])
        take = np.array(list(range(K)) + [K, K + 1, K + 2, K + 1, K + 2])
        return fid, owner, take

    # ---- distances ---------------------------------------------------------------------------
    def _dist(self, fid, val, dcol, drow, smooth: bool):
        """Per point distance d (cost form when ``smooth``, else delta) and dd/d(col,row); NaN -> delta_max, 0."""
        p = self.params
        line = fid == LINES
        if smooth:
            eps = p.smooth_eps_m
            root = np.sqrt(val * val + eps * eps)
            d = np.where(line, -val, root - eps)
            g = np.where(line, -1.0, val / root)
        else:
            d = np.where(line, np.maximum(-val, 0.0), np.abs(val))
            g = np.zeros_like(d)
        nan = ~np.isfinite(val)
        d = np.where(nan, p.delta_max, np.minimum(d, p.delta_max))
        g = np.where(nan, 0.0, g)
        return d, g * dcol, g * drow

    # ---- update ------------------------------------------------------------------------------
    def update(self, dts: dict, resolution: float, pose: np.ndarray) -> UpdateReport:
        """One belief update from the frame's distance transforms (module doc). Never raises."""
        t0, c0 = time.perf_counter(), time.process_time()

        def done(rep: UpdateReport) -> UpdateReport:
            rep.seconds = time.perf_counter() - t0
            rep.cpu_seconds = time.process_time() - c0
            return rep

        why = check_frame(dts, resolution, pose)
        if why:
            return done(UpdateReport(False, 0, why + "; estimate unchanged"))
        try:
            return done(self._update(dts, float(resolution), np.asarray(pose, float)))
        except Exception as err:   # noqa: BLE001 - the contract: never raise out of the pipeline
            return done(UpdateReport(False, 0, f"internal error {type(err).__name__}: {err}; estimate unchanged"))

    def _update(self, dts: dict, resolution: float, pose: np.ndarray) -> UpdateReport:
        p, m = self.params, self.model
        grid = FieldGrid(dts, resolution, pose, p.delta_max, p.line_blur_m / resolution)
        if grid.n_valid == 0:
            return UpdateReport(False, 0, "frame has no valid pixels (every distance transform is NaN); "
                                          "estimate unchanged")
        sample = FieldSampler(grid)
        margin_px = p.view_margin_m / resolution
        mu, var = m.mean, m.var

        # knots in view: rendered, point inside the grid with data
        knots = np.flatnonzero(self._rendered_knots(mu))
        k_fid = np.where(m.ptype[knots] == LINE, LINES, EDGE)
        k_base = grid.pixels(m.base[knots])
        k_dir = m.normal[knots] @ grid.A.T
        val, _, _ = sample(k_fid, k_base + mu[knots, None] * k_dir, margin_px)
        ok = np.isfinite(val)
        knots, k_fid, k_base, k_dir = knots[ok], k_fid[ok], k_base[ok], k_dir[ok]

        # ports in view: every point of the line at the mean inside the grid with data
        ports = np.arange(len(m.ports))
        pidx = np.array([pp.params for pp in m.ports], dtype=int).reshape(-1, 4)
        if ports.size:
            fid, _, take = self._port_fields()
            pts = self.port_points(ports, mu[pidx][:, None, :])[:, 0][:, take]
            fid = np.broadcast_to(fid, pts.shape[:2])
            val, _, _ = sample(fid, grid.pixels(pts.reshape(-1, 2)).reshape(pts.shape), margin_px)
            ok = np.isfinite(val).all(axis=1)
            ports, pidx = ports[ok], pidx[ok]

        n_in = knots.size + pidx.size
        in_view = np.sort(np.concatenate([knots, pidx.ravel()]))
        if n_in == 0:
            return UpdateReport(False, 0, "no parameters in view (no rendered knot or port line inside the "
                                          "grid where the distance transforms have data); estimate unchanged")

        new_mean = mu.copy()
        rep = UpdateReport(True, int(n_in), "", 0.0, 0.0, n_knots=int(knots.size), n_ports=int(ports.size),
                           in_view=in_view)
        solved = []    # (indices, delta at the old mean, delta at the new mean) per problem
        problems = (("knot", knots, lambda: KnotProblem(self, sample, knots, k_fid, k_base, k_dir)),
                    ("port", pidx, lambda: PortProblem(self, sample, grid, ports, pidx)))
        for name, idx, make in problems:
            if not idx.size:
                continue
            prob = make()
            x, c_before, c_after, nit, nfev, why = prob.solve()
            if why:
                return UpdateReport(False, int(n_in), f"{name} update rejected: {why}; estimate unchanged",
                                    rep.cost_before + c_before, rep.cost_after + c_after, n_knots=int(knots.size),
                                    n_ports=int(ports.size), in_view=in_view)
            new_mean[idx] = x
            solved.append((idx.ravel(), prob.delta(mu[idx]).ravel(), prob.delta(x).ravel()))
            rep.cost_before += c_before
            rep.cost_after += c_after
            rep.iterations += nit
            rep.evaluations += nfev

        if m.corners:   # per-corner shapes, at the frame's new knots and ports (module doc)
            prob = CornerProblem.in_view(self, sample, grid, new_mean, margin_px)
            if prob is not None:
                x, c_before, c_after, nit, nfev, why = prob.solve()
                if why:
                    return UpdateReport(False, int(n_in), f"corner update rejected: {why}; estimate unchanged",
                                        rep.cost_before + c_before, rep.cost_after + c_after,
                                        n_knots=int(knots.size), n_ports=int(ports.size), in_view=in_view)
                idx = prob.idx
                solved.append((idx, prob.delta(mu[idx]), prob.delta(x)))
                new_mean[idx] = x
                rep.cost_before += c_before
                rep.cost_after += c_after
                rep.iterations += nit
                rep.evaluations += nfev
                rep.n_corners = int(idx.size)
                rep.n_in_view = int(n_in + idx.size)
                rep.in_view = np.sort(np.concatenate([in_view, idx]))

        # variances: shrink by the likelihood at the new mean (module doc)
        idx, d_before, d_after = (np.concatenate(parts) for parts in zip(*solved))
        L = np.clip(1.0 - d_after / p.delta_max, 0.0, 1.0)
        floor = np.where(self._is_angle[idx], p.var_floor_rad2, p.var_floor_m2)
        new_var = var.copy()
        new_var[idx] = np.maximum(var[idx] * (1.0 - p.w_sigma * L), np.minimum(var[idx], floor))
        m.mean, m.var = new_mean, new_var
        rep.delta_before, rep.delta_after = float(d_before.mean()), float(d_after.mean())
        corners = f" and {rep.n_corners} corners" if rep.n_corners else ""
        rep.message = (f"updated {knots.size} knot parameters and {ports.size} ports{corners}; mean delta "
                       f"{rep.delta_before:.3f} -> {rep.delta_after:.3f} m")
        return rep

    def _bounds(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Bounded step per frame, intersected with the physical ranges (module doc)."""
        p, m = self.params, self.model
        mu, sd = m.mean[idx], np.sqrt(m.var[idx])
        angle = self._is_angle[idx]
        step = np.minimum(p.max_step_sigmas * sd, np.where(angle, p.max_step_rad, p.max_step_m))
        lo, hi = mu - step, mu + step
        t = m.ptype[idx]
        phys_lo = np.full(idx.shape, -np.inf)
        phys_hi = np.full(idx.shape, np.inf)
        phys_lo[t == PORT_D], phys_hi[t == PORT_D] = 0.0, self._edge_len[idx][t == PORT_D]
        phys_lo[angle], phys_hi[angle] = -p.max_port_angle_rad, p.max_port_angle_rad
        wid = (t == PORT_R) | (t == PORT_L)
        phys_lo[wid] = p.min_port_half_m
        corner = t == CORNER   # unitless: the step in sigmas only, within [0, CORNER_K_MAX]
        step[corner] = p.max_step_sigmas * sd[corner]
        lo[corner], hi[corner] = mu[corner] - step[corner], mu[corner] + step[corner]
        phys_lo[corner], phys_hi[corner] = 0.0, CORNER_K_MAX
        # never exclude the current mean (a prior outside the physical range may stay where it is)
        lo = np.minimum(np.maximum(lo, phys_lo), mu)
        hi = np.maximum(np.minimum(hi, phys_hi), mu)
        return lo, hi
