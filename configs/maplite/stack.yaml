# MapLite stack tunables (src.runtime.maplite.stack.StackParams, whose defaults are these values;
# tests/test_config_defaults.py checks it). Thesis values name their section; "ours" marks values the
# thesis does not give. The emulated compute latency is the simulator's (configs/maplite/world.yaml sim).
wheelbase: 2.7               # ours: Toyota Prius wheelbase (the thesis's car, 3.4)
lookahead: 8.0               # 3.4.1: pure pursuit lookahead d = 8 m (at speed)
min_lookahead: 4.0           # ours: lookahead at low speed (junction turns) ...
lookahead_time: 1.0          # ours: ... d(v) = clip(lookahead_time v, min_lookahead, lookahead)
max_steer: 0.55              # ours: Prius-like road-wheel limit (rad)
alpha: 0.1                   # 5.5.2: speed law alpha
recalculate_threshold: 8.0   # 3.3.4 Algorithm 1 recalculate_threshold (ours: value not given)
goal_tolerance: 30.0         # ours: goals farther than this from the graph are rejected
start_tolerance: 50.0        # ours: a registered pose farther than this from the graph is a lost localization
                             # (status 'localization_lost', not 'no_route'); no route is planned from it
max_turn_deg: 135.0          # ours: no junction turn sharper than this anywhere on a route (A* over directed
                             # edges; 6 of the benchmark map's 531 junction turns; seed 0 departed at a 160 deg one)
degraded_speed: 3.0          # ours: speed cap while coasting on odometry / off the segmented road
turn_speed: 3.5              # ours: speed cap for left/right turns at intersections
junction_stop: 8.0            # ours: a goal at an intersection node: stop this far before it (= lookahead)
junction_cluster_gap: 25.0   # ours: ... or before the first of its junction's nodes on the route (each this close
                             # to the next): one junction split by OSM into several nodes is stopped before, not inside
odom_timeout: 0.5            # ours: wheel-speed silence that counts as a dropout (s)
diverged_slow_after: 5       # ours: failed registrations in a row before slowing down
road_end_distance: 8.0       # ours: goal point nearer than this (= lookahead) and ...
road_end_gap: 5.0            # ours: ... farther than this from r_n: the perceived road ends, stop ...
road_end_margin: 3.0         # ours: ... this far before the goal point
steer_pid: [8.0, 0.0, 0.1]   # 3.4.1: steering PID (kp, ki, kd) -> steering rate (ours: gains)
speed_pid: [1.5, 0.3, 0.0]   # 3.4.1: speed PID (kp, ki, kd) -> acceleration (ours: gains)
max_steer_rate: 0.8          # ours (rad/s)
max_accel: 1.5               # ours (m/s^2)
max_brake: 4.0               # ours (m/s^2)
variational_every: 2         # ours: variational planner on every 2nd scan (5 Hz)
wheel_speed_var: 0.0025      # ours: EKF wheel-speed variance (m/s)^2
yaw_rate_var: 0.0001         # ours: EKF yaw-rate variance (rad/s)^2
registration: true           # 3.4.4 ablation 1: false = map fixed to odometry
variational: true            # 3.4.4 ablation 2: false = follow the route reference directly
smart_replanning: true       # 3.4.4 ablation 4: false = A* on every map update
speed:                       # 3.4.1 dynamic speed controller, four limits
  v_max: 8.0                 # 5.5.2: v_max = 10-20 mph (here 17.9 mph)
  a_accel: 1.0               # 3.4.1 limit 2 (ours: value)
  a_decel: 2.0               # 3.4.1 limit 3 (ours: value)
  a_lat: 1.5                 # 3.4.1 limit 4 (ours: value)
  horizon: 40.0              # 3.4.1 "simulating the pure pursuit controller forward a fixed distance" (ours: 40 m)
  step: 1.0                  # ours: forward-simulation step (m)
reg:                         # 3.3.3 topometric registration
  r_w: 3.0                   # 3.3.3 r_w (ours: half of the 5-7 m roads)
  s: 300                     # 3.3.3 s: points sampled per scan (ours: value)
  b_road: 0.5                # 3.3.3 b: share of road points in the sample (ours: value)
  b_odom: 0.05               # 3.3.3 b: odometry scale factor (ours: value)
  heading_scale: 10.0        # ours: metres per radian in ||x - x_pred||
  p_floor: 0.05              # ours: point-likelihood floor (segmentation error rate)
  levels: [[1.0, 0.02, 3], [0.5, 0.01, 2], [0.25, 0.005, 2]]   # ours: coarse-to-fine (xy m, theta rad, half width)
  recovery_levels: [[2.0, 0.03, 5]]   # ours: wide first level after repeated failures
  min_road_points: 20        # ours
  min_road_fit: 0.5          # ours: divergence test
  max_correction: 4.0        # ours: divergence test (m)
  recovery_after: 10         # ours: failures in a row before the wide recovery search
  recovery_correction: 12.0  # ours: divergence test while recovering (m)
  along_range: 20.0          # ours: along-road re-anchoring: shifts along the heading up to +-20 m (0 = off)
  along_step: 1.0            # ours: shift step (m)
  along_points: 1000         # ours: scan points for the along-road profile and its refinement
  along_min_shift: 2.0       # ours: smaller shifts are left to the grid search (m)
  along_gain: 0.05           # ours: cost decrease per point the shift must bring over the local pose
  along_unique: 0.03         # ours: runner-up beyond along_exclusion must be this much worse per point
  along_exclusion: 4.0       # ours: m around the minimum that belong to it
  along_confirm: 2           # ours: consecutive scans with the same shift before the jump
  along_agree: 2.0           # ours: m within which consecutive shifts agree
var:                         # 3.3.5 variational planner
  sensor_range: 30.0         # 3.3.5 X (ours: 30 m)
  goal_range: 22.0           # ours
  cell: 0.5                  # ours
  w_g: [1.0, 0.5]            # 3.3.5 W_g (ours: values)
  w_q: [8.0, 0.2, 0.5]       # 3.3.5 W_q for J_d, J_l, J_kappa (ours: values; J_d heavy: a junction corner is not cut)
  r_c: 2.0                   # ours: clearance that costs nothing in J_d
  n_ctrl: 6                  # ours: B-spline control points
  k: 24                      # 3.3.5 k spline samples (ours: value)
  smooth_cells: 1.5          # ours
  reach_radius: 4.5          # ours: road components farther from the car are segmentation noise
  min_road_points: 30        # ours
  max_iter: 20               # ours
  max_fun: 40                # ours
