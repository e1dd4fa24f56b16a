# Online structured HD map estimator, MapLite 2.0 belief update (thesis 4.3.3 "Belief Update";
# src/runtime/maplite2/hdmap/estimator/). Read by load_estimator_params(cfg) -> HDMapEstimatorParams.
# The thesis gives delta_max only; W_mu and W_Sigma were "tuned for best performance" without
# values. Every other value is ours; the measurements behind them are in experiments/README.md,
# "HD map estimator: design measurements".

delta_max: 10.0            # thesis: m, the distance transforms' clip; likelihood 1 - delta / delta_max
w_mu: [1.0, 0.2]           # thesis W_mu (values ours, tuned on the val map): weights of the likelihood and the prior
w_sigma: 0.3               # thesis W_Sigma (value ours): sigma_t^2 = sigma^2 (1 - w_sigma * likelihood)
prior_huber_sigmas: 0.5    # ours, beyond the thesis: the knots' prior is Gaussian within 0.5 sigma, linear
                           #   beyond (Huber): OSM offsets are heavy-tailed
w_smooth: 0.05             # ours, beyond the thesis: weight of the squared second difference of
                           #   consecutive knot offsets (per boundary / lane line); 0 disables
smooth_eps_m: 0.1          # ours: |v| -> sqrt(v^2 + eps^2) - eps in the cost (a differentiable edge)
edge_tau_m: 0.2            # ours: oriented boundary cost, slope sign * clip(E, -tau, tau) / tau along the
                           #   knot normal: a boundary is not pulled onto the road's other edge
edge_step_m: 0.1           # ours: spacing (m) of the sampled normal profile of that cost (half a 0.2 m cell)
w_fold: 1.0                # ours: weight of the squared shortfall of a cross-section's width lb - rb below
min_width_m: 3.0           #   min_width_m (one lane): keeps a far-off prior from folding the road (bow tie)
line_blur_m: 0.2           # ours: Gaussian sigma (m) on the lane-line field: rounds the ridge of a 1-2 cell line
view_margin_m: 0.5         # ours: in view = every point of X(theta) this far inside the grid, with data
port_samples: 5            # ours: points along a port line (as src/runtime/maplite2/hdmap/render.py)
max_step_sigmas: 3.0       # ours: a parameter moves at most 3 prior sigmas per frame ...
max_step_m: 7.5            # ours: ... and at most 7.5 m (metre parameters): limits a knot seen in one or two frames
max_step_rad: 0.5          # ours: ... or 0.5 rad (port angles)
min_port_half_m: 0.5       # ours: port_r / port_l >= 0.5 m
max_port_angle_rad: 1.2    # ours: |port_a| <= 1.2 rad
var_floor_m2: 0.01         # ours: the update never shrinks a variance below (0.1 m)^2 ...
var_floor_rad2: 0.0001     # ours: ... or (0.01 rad)^2
max_iter: 60               # ours: L-BFGS-B iterations per problem and frame; the next frame continues
ftol: 1.0e-7               # ours: L-BFGS-B relative cost tolerance (smaller costs time, no gain)
gtol: 1.0e-5               # ours: L-BFGS-B projected-gradient tolerance
fd_step_m: 0.01            # ours: central finite-difference step of port_d (a, r, l: analytic)
cost_tolerance: 1.0e-9     # ours: a result whose cost rose by more than this (relative) is rejected
w_corner: 1.0              # ours, beyond the thesis (per-corner models only): likelihood weight of each of a
                           #   corner curve's 9 points, x one knot's
