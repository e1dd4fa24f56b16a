# Online structured HD map estimator, MapLite 2.0 belief update (thesis 4.3.3 "Belief Update";
# src/runtime/maplite2/hdmap/estimator.py, whose docstring gives the cost and the update rules).
# Read by src.runtime.maplite2.hdmap.estimator.load_estimator_params(cfg) -> HDMapEstimatorParams.
# The thesis gives delta_max only; W_mu and W_Sigma were "tuned for best performance" without
# values. Every other value is ours, measured in tests/hdmap/test_hdmap_estimator.py and
# experiments/bench_hdmap_estimator.py.

delta_max: 10.0            # thesis: m, the distance transforms' clip; likelihood 1 - delta / delta_max
w_mu: [1.0, 0.2]           # thesis W_mu (values ours, tuned on the val map: 4 drives through Anglet
                           #   gave mean swath IoU 0.722 / 0.731 / 0.736 / 0.734 at 0.05 / 0.1 / 0.2 / 0.4):
                           #   weight of the likelihood; of the prior's negative log (x - mu)^2 / (2 sigma^2)
w_sigma: 0.3               # thesis W_Sigma (value ours): sigma_t^2 = sigma^2 (1 - w_sigma * likelihood)
prior_huber_sigmas: 0.5    # ours, beyond the thesis: the knots' prior term is the Gaussian's (x - mu)^2 / (2 sigma^2)
                           #   within 0.5 sigma and linear beyond (Huber; 0 = the thesis's Gaussian): OSM offsets are
                           #   heavy-tailed, and a prior that pulls back harder the further the evidence moves a
                           #   knot caps its move per frame at w_mu[0] / delta_max * sigma^2 / w_mu[1] (~4 m for
                           #   the fitted sigma ~2.9 m), so a knot seen in few frames stays metres off. With
                           #   max_step_m 5: Oracle IoU
                           #   on 4 SD draws at 8 m, val Anglet (all 10): Gaussian 0.903 (0.926); 1.5: 0.903
                           #   (0.925); 1.0: 0.908 (0.928); 0.75: 0.914 (0.931); 0.5: 0.918 (0.933); 0.25: 0.921
                           #   (0.934). MapLite 2.0 on the benchmark's draw, val Anglet: 0.9654 / 0.9655 / 0.9665 /
                           #   0.9654 at Gaussian / 1.0 / 0.5 / 0.25 (0.5 chosen)
w_smooth: 0.05             # ours, beyond the thesis: weight of the squared second difference of
                           #   consecutive knot offsets (per boundary / lane line); 0 disables
smooth_eps_m: 0.1          # ours: |v| -> sqrt(v^2 + eps^2) - eps in the cost (a differentiable edge)
edge_tau_m: 0.2            # ours (issue 7): oriented boundary cost, slope sign * clip(E, -tau, tau) / tau along
                           #   the knot normal (val map Anglet, 5 drives, IoU MapLite 2.0 / Oracle:
                           #   0.941 / 0.938 at 0.2, 0.940 / 0.936 at 0.5, 0.935 / 0.929 at 1.0)
edge_step_m: 0.1           # ours: spacing (m) of the sampled normal profile of that cost (half a 0.2 m cell)
w_fold: 1.0                # ours: weight of the squared shortfall of a cross-section's width lb - rb below
min_width_m: 3.0           #   min_width_m (one lane), for knots whose rb and lb are both in view: with the SD
                           #   map off by more than the road width a boundary can start beyond the far edge,
                           #   and the oriented cost then walks it across its partner (a folded, bow-tie road).
                           #   With max_step_m 5: Oracle IoU over 4 SD draws at the world's 8 m (draws 0 / 3 /
                           #   5 / 6), val Anglet / all 10 sequences: off 0.910 (all); w 1, 2 m 0.919;
                           #   w 1, 3 m 0.903 / 0.926;
                           #   w 10, 2 m 0.902 / 0.925; w 10, 3 m 0.903 / 0.926; w 10, 4 m 0.903 / 0.925
line_blur_m: 0.2          # ours: Gaussian sigma (m) on the lane-line field: rounds the ridge of a 1-2 cell line
view_margin_m: 0.5         # ours: in view = every point of X(theta) this far inside the grid, with data
port_samples: 5            # ours: points along a port line (as src/runtime/maplite2/hdmap/render.py)
max_step_sigmas: 3.0       # ours: a parameter moves at most 3 prior sigmas per frame ...
max_step_m: 7.5            # ours: ... and at most 7.5 m (metre parameters) ... With the robust knot prior the step
                           #   bound is what limits a knot seen in one or two frames. MapLite 2.0 IoU over 8 SD
                           #   draws at 8 m, val Anglet (all 10 sequences): 5 m 0.934 (0.941), 7.5 m 0.948
                           #   (0.947), 10 m 0.946 (0.946); on the benchmark's own draw, Anglet 0.9665 / 0.9646
                           #   / 0.9663
max_step_rad: 0.5          # ours: ... or 0.5 rad (port angles)
min_port_half_m: 0.5       # ours: port_r / port_l >= 0.5 m
max_port_angle_rad: 1.2    # ours: |port_a| <= 1.2 rad
var_floor_m2: 0.01         # ours: the update never shrinks a variance below (0.1 m)^2 ...
var_floor_rad2: 0.0001     # ours: ... or (0.01 rad)^2
max_iter: 60               # ours: L-BFGS-B iterations per problem (knots, ports) and frame; the next frame
                           #   continues (val IoU unchanged vs 200; the worst intersection frame 2x faster)
ftol: 1.0e-7               # ours: L-BFGS-B relative cost tolerance (1e-10 cost 1.4x the time, no gain)
gtol: 1.0e-5               # ours: L-BFGS-B projected-gradient tolerance
fd_step_m: 0.01            # ours: central finite-difference step of port_d (a, r, l: analytic)
cost_tolerance: 1.0e-9     # ours: a result whose cost rose by more than this (relative) is rejected
w_corner: 1.0              # ours, beyond the thesis (per-corner models only): likelihood weight of each of a
                           #   corner curve's 9 points, x one knot's (val map Anglet, MapLite 2.0 IoU
                           #   0.954 / 0.961 / 0.965 / 0.966 / 0.967 at 1/9 / 1/3 / 1 / 20/9 / 50/9)
