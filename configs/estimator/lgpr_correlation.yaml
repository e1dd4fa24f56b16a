# LGPR correlation localizer (thesis 5.4.2): Eq. 5.1 over the overlapping channels, maximised by
# an adaptive particle swarm over the 5-DOF pose (x, y, yaw, roll, pitch) in the map tunnel.
# The thesis gives no numbers for the swarm ([32] tunes them online); every value below marked
# "ours" is our choice, measured in experiments/bench_lgpr_correlation.py and tests/estimators.
# Read by src.runtime.lgpr.correlation.localize_run(map_run, target_run, cfg) / CorrelationConfig, RunConfig.

# -- search levels: "the number of particles, the size of the search region, and the number of
#    iterations are tuned online" (5.4.2). Levels run in order until one's best r reaches `accept`.
levels:
  - name: tracking            # around the motion-model prior when correlations are high (5.4.2)
    along_m: 0.25             # ours: half-width of the region, along the prior's heading
    lateral_m: 0.25           # ours
    yaw_deg: 1.0              # ours: the prior's yaw comes from many sweeps (see yaw_smoothing)
    roll_deg: 1.0             # ours: roll/pitch only shift channel depths (5.4.2), body motion ~1 deg
    pitch_deg: 1.0            # ours
    particles: 24             # ours
    iterations: 5             # ours
    accept: 0.4               # ours: a valid tracking fix ends the search
    min_correlation: 0.4      # ours: below this the level has no fix. Unrelated ground reaches
                              # r ~0.3 (p90) / 0.42 (max) over this region (tests/estimators)
    lattice_step_m: 0.0       # random initial swarm (plus the prior itself)
    min_overlap: 0            # 0: the global min_overlap
  - name: local               # "a more exhaustive search if the correlations indicate a poor match"
    along_m: 0.8
    lateral_m: 0.8
    yaw_deg: 3.0
    roll_deg: 1.0
    pitch_deg: 1.0
    particles: 16
    iterations: 5
    accept: 0.6
    min_correlation: 0.5      # ours: a wider region has more chances of a false peak (max ~0.48)
    lattice_step_m: 0.16      # ours: the swarm starts at the best points of a lattice finer than the peak (~0.3 m)
    min_overlap: 6            # ours: partial-overlap matches are noisier (fewer channels) and fool wide searches
  - name: wide                # +-2 m: the LGPR unit's GPS error is ~1.2 m (5.4.2, 6.5.3)
    along_m: 2.0
    lateral_m: 2.0
    yaw_deg: 3.0
    roll_deg: 1.0
    pitch_deg: 1.0
    particles: 16
    iterations: 5
    accept: 0.0
    min_correlation: 0.6      # ours: unrelated ground reaches ~0.56 over +-2 m
    lattice_step_m: 0.2       # ours: 21 x 21 lattice
    min_overlap: 8            # ours: acquisition from the GPS prior needs near-full overlap (run 27, snow:
                              # a u=7, r=0.62 false peak when the truth lay outside +-2 m)
min_overlap: 4                # ours: fewer overlapping channels (u in 1..11, 5.4.2) -> "no fix"
escalation_margin: 0.05       # ours: a wider level's fix must beat a narrower one's r by this
inertia: 0.729                # ours: Clerc-Kennedy constriction PSO constants
cognitive: 1.494              # ours
social: 1.494                 # ours
max_velocity: 0.5             # ours: per iteration, in region half-widths
max_lag_bins: 3               # ours: depth shift range for roll/pitch (1 deg pitch ~ 1 bin, radar model)
yaw_polish_deg: 1.0           # ours: final parabola fit of r over yaw (one sweep barely sees yaw)
seed: 0

# -- causal run along a target run (localize_run; evaluation of thesis 6.3.1) and its tracker
#    (src/runtime/lgpr/tracking.py, TrackerConfig; the dual EKF's noise: FusionConfig in fusion.py)
map_poses: ground_truth       # ground_truth (RTK) | lgpr_gps (the unit's own GPS: LGPR-GPS frame, 5.4.2)
every: 1                      # localize every k-th sweep (1: the sensor's 126 Hz, 5.4.1)
max_frames: 0                 # 0: whole run
# none: the fixes alone (thesis 5.7.4 scores Table 5.1 on the localizer directly); ekf: through the
# dual EKF of 5.4.3 on the run's wheel encoders and IMU (localize_run(..., odometry=...), or
# `evaluate.py benchmark=weather benchmark.fusion=ekf`). Off by default: clear weather gets slightly
# worse (experiments/README.md, "LGPR tracking: fusion in the dual EKF")
fusion: none
lost_after_s: 0.5             # ours: no fix for this long -> re-initialise from the unit's GPS
velocity_window_s: 0.25       # ours: constant-velocity motion model, a line fitted to recent fixes (no odometry)
velocity_outlier_m: 0.2       # ours: that line refitted without fixes farther than this off it
yaw_smoothing: 0.2            # ours: weight of a new fix's yaw against the predicted yaw
max_yaw_rate: 1.0             # ours: rad/s clip of the motion model
yaw_rate_window_s: 0.75       # ours: yaw rate = slope of the sweeps' own yaws over this window
yaw_from_course: false        # ours: predicted yaw from the course of the fixes; off: on the default
                              # dataset it raised yaw RMSE on curves (0.42 -> 1.07 deg, run 1 on map 2)
min_course_speed: 1.0         # ours: m/s, used with yaw_from_course
track_levels: [tracking, local]
gps_levels: [local, wide]
