"""The HD map estimator's tunables and their loader (thesis 4.3.3, "Belief Update").

``HDMapEstimatorParams`` holds the belief update's weights (the thesis's W_mu, W_Sigma and
delta_max) and our solver and robustness settings; configs/estimator/hdmap.yaml gives each value
with its thesis section or "ours" and why. ``load_estimator_params`` reads that file's mapping.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from src.utils.config import from_mapping

CONFIG_FILE = "configs/estimator/hdmap.yaml"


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


def load_estimator_params(cfg: dict | HDMapEstimatorParams | None = None,
                          where: str = CONFIG_FILE) -> HDMapEstimatorParams:
    """Params from a mapping with the fields of HDMapEstimatorParams (configs/estimator/hdmap.yaml),
    an instance, or None = defaults. ValueError: an unknown key (naming ``where``) or a bad value."""
    params = from_mapping(HDMapEstimatorParams, cfg, where)
    if cfg is not None and not isinstance(cfg, HDMapEstimatorParams):
        params.w_mu = tuple(float(v) for v in params.w_mu)    # a YAML list -> (likelihood, prior)
    return params.validate()
