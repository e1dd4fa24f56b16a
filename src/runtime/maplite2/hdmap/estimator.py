"""Online structured HD map estimator: the MapLite 2.0 belief update (thesis 4.3.3, "Belief Update").

Per frame, the distance transforms of the segmented BEV (thesis 4.3.2: road, intersection, lane
line, signed, clipped at delta_max = 10 m, NaN where no data; src.runtime.maplite2.distance_transforms)
update the HD map model's Gaussian belief N(mu, Sigma) (src.runtime.maplite2.hdmap.model, one flat
``mean`` / ``var``). Grid: src.maps.hd_raster's convention, centred on the vehicle ``pose``.

Theta_t (in view). A parameter is in view when every point of its X(theta) at the current mean
lies inside the grid, ``view_margin_m`` from its border, where its distance transform has data
(the four bilinear cells finite). Knot parameters are only candidates while they are rendered
(between the edge's ports at the current mean, as src.runtime.maplite2.hdmap.render draws them); the four
parameters of a port move one port line and are in view together. All other parameters are not
touched: their mean and variance stay bit-for-bit unchanged.

Distance delta per parameter (Table 4.1), by bilinear lookup of the signed transforms (the signed
field is interpolated, then the distance taken, so that the zero crossing lies on the class edge):
- segment boundaries rb / lb lie on the EDGE of the road region. Ours: the road region is the
  drivable surface (road, intersection and lane-line cells: where any of the three transforms is
  > 0), and E is its own signed transform (src.runtime.maplite2.distance_transforms, same
  delta_max, NaN where the frame has no data), computed once per frame; delta = |E|. The road
  class alone would put an edge at every painted line and at the road / intersection seam, and
  max(SDT_c) is only ~1 cell deep next to those seams.
  Ours, the cost of a boundary is ORIENTED (issue 7): |E| has a minimum on every edge, so a prior
  off by more than half the road width starts nearer the wrong edge (the other side of the road, a
  parked car's outline, the curb of a neighbouring road) and is pulled onto it: rb and lb collapse
  together, the road leaves the driven lane (Anglet drive2 / 3 / 4 lost 10-25 % of their trace
  accuracy, with ground-truth labels too). A right boundary must have the road on its inner (+n)
  side, a left one on its -n side, so along the knot's normal the cost's slope is
  sign * clip(E, -tau, tau) / tau (sign +1 for rb, -1 for lb; tau = ``edge_tau_m``): inside the
  road the boundary moves outwards, outside it moves inwards, and only an edge with the road on the
  inner side is a minimum. The cost is that slope's integral along the normal over the frame's
  step bounds (sampled every ``edge_step_m``, trapezoid; NaN = no data = slope 0), exact and
  piecewise quadratic, shifted so that its minimum over the bounds is 0. Near the right edge it
  equals |E| (slope +-1 beyond tau), so a wrong feature still pulls at most 1 per metre.
- ports: the port line lies on the edge of the intersection region, |SDT_intersection|, with
  X(theta) per parameter as the thesis describes: port_d the port centre (the point at distance
  theta_d from the node), port_a ``port_samples`` points along the line, port_r / port_l the
  line's right / left end. Ours: an end is also scored against the road-region edge |E| (delta =
  the mean of the two): it is the road's corner, and on the intersection edge alone a too-short
  port line has delta = 0, so theta_r / theta_l would have no measurement.
- lane lines lie ON the lane-line class: delta = max(-SDT_lane_line, 0), the distance to the
  nearest line cell. Ours: the lane-line field is blurred (Gaussian, ``line_blur_m``) before the
  lookup: a painted line is 1-2 cells wide, and the bilinear ridge of its raw transform is a sharp
  kink on the line's centre, on which L-BFGS-B's line search stalls.

Mean update. The thesis maximises the likelihoods 1 - delta / delta_max and the prior
P(mu_t | Theta_{t-1}) combined through the weights W_mu. Ours, written as a cost to minimise over
the in-view parameters x (mu, sigma^2 = the previous belief):

    J(x) = sum_i  w_mu[0] * d_i(x) / delta_max                  (= w_mu[0] * (1 - likelihood_i) + const)
         + sum_i  w_mu[1] * rho((x_i - mu_i) / sigma_i)          (prior; rho(z) = z^2 / 2: the Gaussian's negative log)
         + w_smooth * sum_triples (theta_a - 2 theta_b + theta_c)^2
         + w_fold * sum_knots max(0, min_width - (lb_k - rb_k))^2

d_i is delta_i with changes that keep the optimiser well posed: a boundary uses the oriented
cost above; elsewhere |.| is smoothed to sqrt(v^2 + eps^2) - eps (eps = ``smooth_eps_m``), and a
lane line uses -SDT_lane_line (negative inside the painted strip, smallest on its centre line)
rather than the flat-bottomed max(., 0). The variance update and the report use delta_i itself.
The linear (not squared) distance keeps the thesis's likelihood shape: the pull of a measurement
is bounded, so a far-off, wrong feature cannot drag a parameter arbitrarily. Each parameter is one
term of the sum over Theta_t.

Smoothness (ours, beyond the thesis; its Fig. 4-6 row 5: one bad point kinks a road): the second
difference of three consecutive rendered knots of the same boundary (rb or lb) or lane line j on
one SD edge, i.e. the kink of the offset profile. A constant offset or a linear widening costs
nothing; a knot pulled off its neighbours by one corrupted measurement costs ~ 12 w_smooth e per
metre. Only triples of three in-view knots are used: an out-of-view neighbour is an unmeasured
guess (often the prior), and tying a measured knot to it would bias the measurement.
``w_smooth = 0`` disables it.

Robust prior (ours, beyond the thesis; knots only): rho is Huber's, z^2 / 2 within
``prior_huber_sigmas`` = c and c |z| - c^2 / 2 beyond (c = 0: the Gaussian everywhere). With the
Gaussian, the prior's pull grows with the move while a consistent measurement pulls at most
w_mu[0] / delta_max per metre, so one frame moves a knot at most w_mu[0] / delta_max * sigma^2 /
w_mu[1] from its mean (4.5 m at sigma = 3 m): a knot seen in one or two frames with an OSM offset
of 8 m stays metres off. OSM offsets are heavy-tailed; beyond c sigma the Huber prior pulls with a
constant w_mu[1] c / sigma, below the measurement's, so consistent evidence moves the knot to the
frame's step bound, while a single wrong feature is still held by the bounded likelihood, the
smoothness term and the step bound.

Width floor (ours, beyond the thesis): for every knot whose rb and lb are both in view, the squared
shortfall of its width lb - rb below ``min_width_m`` (one lane). With the SD map off by more than
the road's width, both boundaries can start beyond the far edge; the oriented cost then walks the
near one inwards across its partner, which walks away, and the cross-section folds (a bow-tie road,
seen on Anglet with the world's 8 m SD error). ``w_fold = 0`` disables it.

Solver: scipy.optimize.minimize (L-BFGS-B), two independent problems (knots and ports do not
share a term while the rendered-knot set is held at the frame's start): the knots with the
analytic gradient (pixel position is affine in theta: base + theta * normal; a boundary's
gradient is its profile's interpolated slope), the ports with
the analytic gradient in port_a / port_r / port_l (a port point is centre + c * direction, c
linear in r and l) and central finite differences in port_d (the centre and its direction follow
the SD polyline), batched over the ports (one evaluation per +-h for all of them). Each problem
gets ``max_iter`` iterations per frame; where that does not converge (slow crawls along the
piecewise-bilinear cost), the next frame continues from the new mean.
Bounded steps: each parameter may move at most min(max_step_sigmas * sigma, max_step_m /
max_step_rad) in one frame, and stays physical (0 <= port_d <= edge length, port_r / port_l >=
min_port_half_m, |port_a| <= max_port_angle_rad).

Intersection corners (ours, beyond the thesis; only for a model in the per-corner mode,
src.runtime.maplite2.hdmap.model): a corner's shape k moves its curve (src.runtime.maplite2.hdmap.render), the
kerb between two port ends, so its X(theta) is ``CORNER_SAMPLES`` points of the curve at fixed
Bezier parameters t, scored like the other boundaries against the road-region edge: delta = the
mean |E| over them (cost form smoothed as above). A corner is in view when the curve is not a
chord whatever k (hdmap_render.corner_control) and every point at the current mean lies in the
grid with data. Third problem, solved after the knots and ports of the frame (its curve's ends
and tangents are taken at their new means: one block-coordinate step per frame, the next frame
continues), with the analytic gradient dB/dk = sin(phi / 2) 2 t (1 - t) (V - B) / S of the rational
Bezier B = (b0 P0 + b1 V + b2 P1) / S; corners are independent given the ports, so the problem is
separable. Its likelihood term is ``w_corner`` x the SUM of its points' distances (each curve point
one term, as a knot's one point; the ports use the mean over their points instead): a unit of k
moves the curve by only ~1-2 m, and with the mean alone the fitted prior (sigma ~0.6) outweighs
even a perfect measurement (a corner off by 1.25 moved 0.4 in 4 oracle frames; with the sum it
reaches the truth). The reported delta is the mean over the points. Bounds: the step max_step_sigmas * sigma and the physical range [0, CORNER_K_MAX];
variance floor ``var_floor_m2``. A model in the global corner mode has no corner parameter and
takes none of this (bit-for-bit the previous estimator).

Variance update (thesis: Sigma_t = [P(Z_t | mu_t), P(mu_t | Z_1:t-1)] W_Sigma^T, "tuned").
Ours: with L_i = 1 - delta_i(mu_t) / delta_max the likelihood at the new mean,
sigma_t^2 = sigma_{t-1}^2 * (1 - w_sigma * L_i), floored at ``var_floor_m2`` / ``var_floor_rad2``
(never raised by the floor): a good measurement (delta ~ 0) shrinks the variance by (1 - w_sigma),
a useless one (delta >= delta_max) leaves it unchanged.

Guards (``update`` never raises): bad shapes / keys / resolution / pose, an all-NaN frame, no
parameter in view, a non-finite or out-of-bounds optimiser result, or a cost higher than at the
start -> ``UpdateReport.ok = False``, the previous estimate kept, ``message`` says why.
numpy, scipy and OpenCV (the drivable-region transform); no torch.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, fields

import cv2
import numpy as np
from scipy.optimize import minimize

from src.runtime.maplite2.hdmap.model import (
    CORNER,
    CORNER_K_MAX,
    LB,
    LINE,
    PORT_A,
    PORT_D,
    PORT_L,
    PORT_R,
    RB,
    TANGENT_HALF_M,
    HDMapModel,
)
from src.runtime.maplite2.hdmap.render import corner_control, corner_geometry
from src.runtime.maplite2.distance_transforms import signed_distance_transform

CLASSES = ("road", "intersection", "lane_line")
EDGE, INTER, LINES = range(3)        # fields sampled: road-region edge E, intersection SDT, lane-line SDT
CORNER_SAMPLES = 9                   # ours: points of a corner's curve in its X(theta) (module doc)


@dataclass
class HDMapEstimatorParams:
    """Estimator tunables; configs/estimator/hdmap.yaml documents each (thesis value or "ours")."""

    delta_max: float = 10.0                 # thesis 4.3.3: metres, where the transforms are clipped
    w_mu: tuple[float, float] = (1.0, 0.2)    # thesis W_mu (tuned, no values given): likelihood, prior
    w_sigma: float = 0.3                    # thesis W_Sigma (tuned): share of the variance a perfect measurement removes
    w_smooth: float = 0.05                  # ours: second-difference smoothness of knot offsets, 0 = off
    smooth_eps_m: float = 0.1               # ours: |v| -> sqrt(v^2 + eps^2) - eps in the cost
    edge_tau_m: float = 0.2                 # ours: oriented boundary cost, slope clip(E, -tau, tau) / tau
    edge_step_m: float = 0.1                # ours: spacing of the oriented boundary cost's normal profile
    w_fold: float = 1.0                     # ours: weight of the squared shortfall of lb - rb below min_width_m
    min_width_m: float = 3.0                # ours: narrowest road cross-section the knots may take (one lane)
    prior_huber_sigmas: float = 0.5         # ours: knots' prior quadratic to this many sigmas, linear beyond
    line_blur_m: float = 0.2                # ours: Gaussian sigma on the lane-line field (rounds its ridge)
    view_margin_m: float = 0.5              # ours: in view = all points this far inside the grid, with data
    port_samples: int = 5                   # ours: points along a port line (src.runtime.maplite2.hdmap.render)
    max_step_sigmas: float = 3.0            # ours: bounded step per frame, in prior sigmas ...
    max_step_m: float = 7.5                 # ours: ... and at most this (metres) ...
    max_step_rad: float = 0.5               # ours: ... or this (port angles)
    min_port_half_m: float = 0.5            # ours: physical lower bound of port_r / port_l
    max_port_angle_rad: float = 1.2         # ours: physical bound of |port_a|
    var_floor_m2: float = 0.01              # ours: the variance update never goes below (0.1 m)^2 ...
    var_floor_rad2: float = 1e-4            # ours: ... or (0.01 rad)^2
    max_iter: int = 60                      # ours: L-BFGS-B iterations per problem and frame
    ftol: float = 1e-7                      # ours: L-BFGS-B relative cost tolerance
    gtol: float = 1e-5                      # ours: L-BFGS-B projected gradient tolerance
    fd_step_m: float = 0.01                 # ours: finite-difference step of port_d
    cost_tolerance: float = 1e-9            # ours: a result whose cost rose by more than this is rejected
    w_corner: float = 1.0                   # ours: likelihood weight of each corner-curve point, x one knot's

    def validate(self) -> HDMapEstimatorParams:
        def bad(name, want):
            raise ValueError(f"hdmap estimator params: {name}={getattr(self, name)!r}; expected {want}")
        positive = ("delta_max", "smooth_eps_m", "edge_tau_m", "edge_step_m", "max_step_sigmas", "max_step_m", "max_step_rad",
                    "min_port_half_m", "max_port_angle_rad", "var_floor_m2", "var_floor_rad2", "ftol", "gtol",
                    "fd_step_m", "w_corner")
        for name in positive:
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
                bad(name, "a finite number > 0")
        for name in ("w_smooth", "line_blur_m", "view_margin_m", "cost_tolerance", "w_fold", "min_width_m",
                     "prior_huber_sigmas"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v >= 0):
                bad(name, "a finite number >= 0")
        w = tuple(float(v) for v in np.ravel(self.w_mu))
        if len(w) != 2 or not all(np.isfinite(w)) or min(w) < 0 or w[0] <= 0:
            bad("w_mu", "[likelihood > 0, prior >= 0]")
        self.w_mu = w
        if not (0 <= self.w_sigma < 1):
            bad("w_sigma", "a number in [0, 1)")
        for name, lo in (("port_samples", 2), ("max_iter", 1)):
            v = getattr(self, name)
            if not (isinstance(v, (int, np.integer)) and v >= lo):
                bad(name, f"an integer >= {lo}")
        return self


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


def load_estimator_params(cfg: dict | None) -> HDMapEstimatorParams:
    """Params from a mapping with the fields of HDMapEstimatorParams (configs/estimator/hdmap.yaml); None = defaults."""
    if cfg is None:
        return HDMapEstimatorParams().validate()
    if isinstance(cfg, HDMapEstimatorParams):
        return cfg.validate()
    try:
        items = dict(cfg)
    except (TypeError, ValueError) as err:
        raise ValueError(f"hdmap estimator config: {type(cfg).__name__}; expected a mapping of "
                         "HDMapEstimatorParams fields") from err
    known = {f.name for f in fields(HDMapEstimatorParams)}
    unknown = sorted(set(items) - known)
    if unknown:
        raise ValueError(f"hdmap estimator config: unknown keys {unknown}; expected some of {sorted(known)}")
    if "w_mu" in items:
        items["w_mu"] = tuple(float(v) for v in items["w_mu"])
    return HDMapEstimatorParams(**items).validate()


# ---- grid access --------------------------------------------------------------------------------
class _Grid:
    """The frame's three sampled fields (E, SDT_intersection, SDT_lane_line) and the map -> pixel map."""

    def __init__(self, dts: dict, resolution: float, pose: np.ndarray, delta_max: float, line_blur_px: float = 0.0):
        road, inter, line = (np.asarray(dts[k], dtype=np.float64) for k in CLASSES)
        self.shape = road.shape
        valid = np.isfinite(road) & np.isfinite(inter) & np.isfinite(line)
        drivable = valid & ((road > 0) | (inter > 0) | (line > 0))
        self.n_valid = int(valid.sum())
        edge = signed_distance_transform(drivable, valid, resolution, delta_max) if self.n_valid else road
        if line_blur_px > 0 and self.n_valid:
            # NaN stays NaN: blur the filled field, then restore the holes
            filled = np.where(np.isfinite(line), line, -delta_max).astype(np.float32)
            line = np.where(np.isfinite(line), cv2.GaussianBlur(filled, (0, 0), line_blur_px), np.nan)
        self.fields = np.stack([edge, inter, line])
        self.flat = self.fields.reshape(3, -1)
        h, w = self.shape
        x, y, yaw = pose
        c, s = np.cos(yaw), np.sin(yaw)
        # (col, row) = A p + b: hd_raster.world_to_pixel
        self.A = np.array([[s, -c], [-c, -s]]) / resolution
        self.b = np.array([w / 2 - 0.5, h / 2 - 0.5]) - self.A @ np.array([x, y])

    def pixels(self, pts: np.ndarray) -> np.ndarray:
        return pts @ self.A.T + self.b


def _bilinear(flat: np.ndarray, w: int, fid, c0, r0, fc, fr):
    i00 = fid * flat.shape[1] + r0 * w + c0
    fl = flat.ravel()
    v00, v01, v10, v11 = fl[i00], fl[i00 + 1], fl[i00 + w], fl[i00 + w + 1]
    top = v00 + fc * (v01 - v00)
    bot = v10 + fc * (v11 - v10)
    val = top + fr * (bot - top)
    dcol = (1 - fr) * (v01 - v00) + fr * (v11 - v10)
    drow = bot - top
    return val, dcol, drow


class _Sampler:
    """Vectorised bilinear lookup of the frame's fields; NaN off the grid (with margin) or off the data."""

    def __init__(self, grid: _Grid):
        self.grid = grid
        self.h, self.w = grid.shape

    def __call__(self, fid: np.ndarray, cr: np.ndarray, margin_px: float = 0.0):
        col, row = cr[..., 0], cr[..., 1]
        h, w = self.h, self.w
        inside = (col >= margin_px) & (col <= w - 1 - margin_px) & (row >= margin_px) & (row <= h - 1 - margin_px)
        c0 = np.clip(np.floor(np.nan_to_num(col)), 0, w - 2).astype(np.int64)
        r0 = np.clip(np.floor(np.nan_to_num(row)), 0, h - 2).astype(np.int64)
        fc, fr = np.clip(col - c0, 0, 1), np.clip(row - r0, 0, 1)
        val, dcol, drow = _bilinear(self.grid.flat, w, fid, c0, r0, fc, fr)
        bad = ~inside | ~np.isfinite(val)
        val = np.where(bad, np.nan, val)
        return val, np.where(bad, 0.0, dcol), np.where(bad, 0.0, drow)


class _PortFrames:
    """Every port's SD edge polyline, concatenated, so that the port centre and outward tangent of
    many ports evaluate in one np.interp (the exact math of EdgeFrame.point / tangent)."""

    def __init__(self, model: HDMapModel):
        xs, px, py, off, length, sign = [], [], [], [], [], []
        o = 0.0
        for p in model.ports:
            fr = model.frames[p.edge]
            xs.append(fr.cum + o)
            px.append(fr.p[:, 0])
            py.append(fr.p[:, 1])
            off.append(o)
            length.append(fr.length)
            sign.append(1.0 if p.end == 0 else -1.0)
            o += fr.length + 10.0                      # a gap keeps each port's lookups on its own edge
        cat = (lambda v: np.concatenate(v)) if xs else (lambda v: np.zeros(0))
        self.xp, self.px, self.py = cat(xs), cat(px), cat(py)
        self.off, self.length, self.sign = np.array(off), np.array(length), np.array(sign)

    def _point(self, ports, s):
        g = self.off[ports][:, None] + np.clip(s, 0.0, self.length[ports][:, None])
        return np.stack([np.interp(g, self.xp, self.px), np.interp(g, self.xp, self.py)], axis=-1)

    def centre_tangent(self, ports: np.ndarray, d: np.ndarray):
        """ports (n,), d (n, V) distances from the node -> centres (n, V, 2), outward unit tangents (n, V, 2)."""
        L = self.length[ports][:, None]
        sign = self.sign[ports][:, None]
        s = np.where(sign > 0, d, L - d)
        h = np.minimum(TANGENT_HALF_M, 0.5 * L)
        a = np.clip(s - h, 0.0, L)
        b = np.clip(s + h, 0.0, L)
        short = b - a < 1e-9
        b = np.where(short, np.minimum(a + 1e-3, L), b)
        a = np.where(b - a < 1e-9, b - 1e-3, a)
        t = self._point(ports, b) - self._point(ports, a)
        n = np.linalg.norm(t, axis=-1, keepdims=True)
        t = t / np.where(n > 1e-12, n, 1.0)
        return self._point(ports, s), t * sign[..., None]


# ---- the estimator ----------------------------------------------------------------------------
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
        n_left = np.stack([-t_out[..., 1], t_out[..., 0]], axis=-1)
        n_fwd = np.stack([-n_left[..., 1], n_left[..., 0]], axis=-1)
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

        why = _check_frame(dts, resolution, pose)
        if why:
            return done(UpdateReport(False, 0, why + "; estimate unchanged"))
        try:
            return done(self._update(dts, float(resolution), np.asarray(pose, float)))
        except Exception as err:   # noqa: BLE001 - the contract: never raise out of the pipeline
            return done(UpdateReport(False, 0, f"internal error {type(err).__name__}: {err}; estimate unchanged"))

    def _update(self, dts: dict, resolution: float, pose: np.ndarray) -> UpdateReport:
        p, m = self.params, self.model
        grid = _Grid(dts, resolution, pose, p.delta_max, p.line_blur_m / resolution)
        if grid.n_valid == 0:
            return UpdateReport(False, 0, "frame has no valid pixels (every distance transform is NaN); "
                                          "estimate unchanged")
        sample = _Sampler(grid)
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
        problems = (("knot", knots, lambda: _KnotProblem(self, sample, knots, k_fid, k_base, k_dir)),
                    ("port", pidx, lambda: _PortProblem(self, sample, grid, ports, pidx)))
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
            prob = _CornerProblem.in_view(self, sample, grid, new_mean, margin_px)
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


def _check_frame(dts, resolution, pose) -> str:
    if not isinstance(dts, dict):
        return f"dts: {type(dts).__name__}; expected a dict with keys {list(CLASSES)}"
    missing = [k for k in CLASSES if k not in dts]
    if missing:
        return f"dts: missing keys {missing}; expected {list(CLASSES)} (signed distance transforms, metres)"
    shapes = {}
    for k in CLASSES:
        try:
            a = np.asarray(dts[k], dtype=np.float64)
        except (TypeError, ValueError):
            return f"dts[{k!r}]: not numeric; expected an (H, W) float array"
        shapes[k] = a.shape
        if a.ndim != 2 or min(a.shape) < 2:
            return f"dts[{k!r}]: shape {a.shape}; expected (H, W) with H, W >= 2"
    if len(set(shapes.values())) != 1:
        return f"dts: shapes {shapes}; expected one (H, W) for every class"
    try:
        r = float(resolution)
    except (TypeError, ValueError):
        return f"resolution: {resolution!r}; expected metres per cell > 0"
    if not (np.isfinite(r) and r > 0):
        return f"resolution: {resolution!r}; expected metres per cell > 0"
    try:
        q = np.asarray(pose, dtype=np.float64)
    except (TypeError, ValueError):
        return f"pose: {pose!r}; expected (x, y, yaw)"
    if q.shape != (3,) or not np.all(np.isfinite(q)):
        return f"pose: shape {q.shape}; expected finite (x, y, yaw) in the SD map's frame"
    return ""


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


class _KnotProblem:
    """J over the in-view knot parameters, analytic gradient (module doc)."""

    def __init__(self, est: HDMapEstimator, sample: _Sampler, knots, fid, base_px, dir_px):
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


class _PortProblem:
    """J over the in-view ports' (d, a, r, l): analytic gradient in a, r, l (a port point is
    centre + c * direction, c linear in r and l), central finite differences in d (the centre and
    the direction follow the SD polyline), batched over the ports (module doc)."""

    def __init__(self, est: HDMapEstimator, sample: _Sampler, grid: _Grid, ports, pidx):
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


class _CornerProblem:
    """J over the in-view corner shapes k (module doc): separable, analytic gradient."""

    def __init__(self, est: HDMapEstimator, sample: _Sampler, grid: _Grid, idx, sin_half, p0, v, p1):
        self.est, self.sample, self.grid, p, m = est, sample, grid, est.params, est.model
        self.idx, self.sin_half = idx, sin_half                   # (n,), (n,)
        self.p0, self.v, self.p1 = p0[:, None], v[:, None], p1[:, None]   # (n, 1, 2)
        self.t = np.linspace(0.0, 1.0, CORNER_SAMPLES + 2)[1:-1][None, :, None]   # (1, T, 1)
        self.mu, self.var = m.mean[idx], m.var[idx]
        self.lo, self.hi = est._bounds(idx)
        self.w_like = p.w_mu[0] * p.w_corner / p.delta_max    # each curve point one term, as a knot's point
        self.w_prior = p.w_mu[1]

    @classmethod
    def in_view(cls, est: HDMapEstimator, sample: _Sampler, grid: _Grid, theta: np.ndarray, margin_px: float):
        """The problem of the corners in view at ``theta`` (module doc), or None."""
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
