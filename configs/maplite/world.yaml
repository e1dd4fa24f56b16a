# The MapLite closed-loop world (src.sim.maplite.world.WorldParams, sensors.SensorParams,
# vehicle.VehicleParams, closed_loop.SimParams).
map: ${paths.real_data_dir}/sd_maps/test.osm.pbf   # real OSM extract (SE Finland, 45 km of roads)
exclude_highways: [motorway, motorway_link, trunk, trunk_link]   # ours: rural-like single carriageways only
world:
  max_displacement: 10.0     # 3.4: OSM errors up to about 10 m
  long_wavelength: [400.0, 1200.0]   # ours
  short_wavelength: [60.0, 150.0]    # ours
  short_amplitude: 0.6       # ours: rms shape error (m)
  modes: 8                   # ours
  width_range: [5.0, 7.0]    # 3.3.3: roads 5-7 m wide
  truth_step: 0.25           # ours
sensors:
  encoder_scale_std: 0.01    # ours
  encoder_noise: 0.05        # ours
  gyro_bias_std: 0.003       # ours: odometry leaves the road within a few hundred metres (Fig. 3-4)
  gyro_noise: 0.01           # ours
  gps_error: 1.5             # ours: GPS only at initialisation (3.4.1)
  gps_heading_error: 0.02    # ours
  n_points: 2500             # ours
  min_range: 2.5             # ours
  max_range: 30.0            # ours
  recall: 0.84               # Table 3.1 linear SVM
  precision: 0.91            # Table 3.1 linear SVM
  edge_blur: 0.4             # ours
vehicle:
  wheelbase: 2.7             # ours: Prius
  max_steer: 0.55            # ours
  max_steer_rate: 0.8        # ours
  steer_lag: 0.15            # ours
  accel_lag: 0.3             # ours
  max_accel: 2.0             # ours
  max_brake: 5.0             # ours
sim:
  dt: 0.05                   # ours: 20 Hz control
  scan_period: 0.1           # ours: 10 Hz lidar
  rmse_period: 1.0           # ours
  rmse_range: 30.0           # 3.4.3
  goal_timeout: 600.0        # ours
  stuck_timeout: 20.0        # ours
  max_failed_goals: 10       # ours: goals given up in a row without moving -> the run ends (log.aborted)
  intervention_cooldown: 3.0 # ours
  reference_wander_std: 0.3  # ours: human-like lateral wander of the reference driver
  reference_wander_length: 40.0   # ours
  perception_latency: 0.0    # emulated compute time (src/sim/maplite/latency.py), 0 = paths apply at once;
  fast_update_latency: 0.0   # evaluate.py benchmark=maplite sets 20 ms (ours, measured), 1.5 ms and
  full_replan_latency: 0.0   # 100 ms (3.3.4: fast_update / A* on the car)
