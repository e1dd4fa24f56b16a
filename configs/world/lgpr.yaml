# The synthetic LGPR world: the embedded default GROUNDED dataset (thesis 5.4, 5.6, 6.3-6.5).
# `python simulate.py world=lgpr [size=full] [seed=1] [world.overwrite=true]`
# Every value below is also the default of the dataclass named in its group's comment; "ours"
# marks values the thesis does not give (chosen so the world shows the measured properties that
# tests/sim/test_lgpr_world.py checks).
_target_: src.sim.lgpr.dataset.generate_dataset
_convert_: all
root: ${paths.data_dir}/grounded_synth
size: ${size}              # default (44 short runs, < 3 min on 2 cores) | full (108 runs, Table 6.3 split)
seed: ${seed}
workers: 2                 # processes, each writing distinct runs
overwrite: false           # true: regenerate even if root holds this dataset (manifest.json)
batch_frames: 512          # frames rendered and written per chunk (ours)
progress: true

subsurface:                # src.sim.lgpr.subsurface.SubsurfaceParams (thesis 5.4: soil type/density, rocks, roots, layers)
  texture_cell_m: 0.21             # ours: (quadratic B-spline) lattice of the fine heterogeneity -> 20-30 cm features the sensor resolves (5.4)
  texture_rank: 48                 # ours: independent depth patterns of the low-rank texture
  texture_depth_smoothing_m: 0.012 # ours: vertical smoothing of texture reflectivity
  texture_amplitude: 1.0           # ours: texture reflectivity std (the unit of every amplitude below)
  max_depth_m: 3.6                 # ours: deepest modelled reflectivity (window is ~3 m, 6.5.2)
  depth_step_m: 0.004              # ours: depth grid of the texture patterns
  layer_depths_m: [0.09, 0.33, 0.75, 1.25, 1.85, 2.45]   # ours: asphalt/base, base/subgrade, 4 geological horizons (5.4 "layer boundaries")
  layer_amplitudes: [2.5, -3.5, 10.0, -10.0, 9.0, -8.0]  # ours: interface reflection strength (sign = permittivity contrast)
  layer_undulation_m: [0.005, 0.02, 0.10, 0.15, 0.20, 0.25]  # ours: std of slow depth undulation per layer
  layer_undulation_cell_m: 14.0    # ours: horizontal scale of that undulation
  layer_medium_m: [0.003, 0.01, 0.04, 0.05, 0.06, 0.07]  # ours: std of metre-scale depth variation
  layer_medium_cell_m: 2.5         # ours
  layer_patch_cell_m: 1.0          # ours: scale of patchy interface strength (horizons pinch out)
  layer_patchiness: 0.9            # ours: relative std of interface strength
  scatterer_cell_m: 0.75           # ours: rock/root point process cell (>= radar.footprint_radius_m)
  rocks_per_cell: 2                # ours
  rock_depth_m: [0.3, 2.9]         # ours
  rock_amplitude: 85.0             # ours: point scatterers are strong single reflectors (5.4 "rocks")
  roots_per_cell: 2                # ours (5.4 "roots")
  root_depth_m: [0.12, 0.7]        # ours
  root_amplitude: 37.0             # ours
  pipe_cell_m: 30.0                # ours: utility pipes, one candidate per cell
  pipe_probability: 0.3            # ours
  pipe_depth_m: [0.7, 1.6]         # ours
  pipe_length_m: [8.0, 40.0]       # ours
  pipe_amplitude: 200.0            # ours: metal pipes clip the int8 range, as on real units
  region_cell_m: 150.0             # ours: regional change of ground character
  region_variation: 0.3            # ours

radar:                     # src.sim.lgpr.radar.RadarParams (thesis 5.4.1, 6.5.2)
  n_channels: 11                   # thesis 5.4.1: 12 elements -> 11 channels
  n_bins: 369                      # thesis 5.4.1: 369 depth bins
  array_width_m: 1.52              # thesis 5.4.1: 152 cm x 61 cm x 7.6 cm array
  mount_height_m: 0.32             # thesis 5.4.1: 32 cm above the ground
  offset_behind_axle_m: 1.10       # ours: trailer-hitch mount (6.5.2) behind a Prius rear axle -> vehicle_to_lgpr.yaml
  axle_height_m: 0.30              # ours: rear-axle centre height (wheel radius), vehicle origin (6.5.1)
  depth_window_m: 3.0              # thesis 6.5.2: "penetrates approximately 3 m"
  nominal_permittivity: 6.25       # ours: v = 0.12 m/ns, a 50 ns window
  wavelet_center_mhz: 250.0        # thesis 5.4: 100-400 MHz band (Ricker centre)
  skin_depth_m: 1.0                # thesis 5.4: skin depths of ~100 cm in Devens
  gain_skin_depth_m: 1.5           # ours: the unit's range gain compensates most of the attenuation
  spreading_ref_m: 0.4             # ours: geometric spreading reference distance
  gain_max_db: 44.0                # ours: range-gain cap (deep bins become noise, 2-3 m penetration, 5.4)
  receiver_noise: 0.013            # ours: receiver noise before the range gain (relative)
  counts_per_unit: 6.5             # ours: int8 counts per unit reflectivity (sets clipping, 6.4.2 int8)
  footprint_sigma0_m: 0.06         # ours: channel footprint width at the surface
  footprint_spread: 0.10           # ours: footprint growth per metre of depth
  footprint_radius_m: 0.75         # ours: footprint cut-off (<= subsurface.scatterer_cell_m)
  footprint_side_lobe: 0.25        # ours: weak wide side lobe that draws hyperbola flanks
  footprint_side_sigma_m: 0.30     # ours: its width
  noise_bank_rows: 2048            # ours: pre-filtered noise traces drawn at random

weather:                   # src.sim.lgpr.weather.WeatherParams (thesis 5.6, 5.7.3, 5.7.4)
  soil_permittivity_clear: 6.25    # ours: equals radar.nominal_permittivity, so clear has no stretch
  rain_permittivity_rise: 1.0      # ours: rain raises soil permittivity -> depth stretch sqrt(eps/eps0) of 1.03-1.08 (5.7.4)
  rain_attenuation_rise: 0.3       # ours: conductivity rise shortens the skin depth (5.7.3 "inhibiting the penetration depth")
  rain_surface_transmission_loss: 0.15  # ours: wet surface reflects more
  snow_depth_max_m: 0.10           # ours: ploughed-road snow/slush under the array
  snow_permittivity: 1.8           # ours: low-permittivity layer (5.7.4 "snow sits mostly above the ground")
  snow_transmission_loss: 0.35     # ours: snow attenuation "would appear as sensor noise" (5.7.4)
  snow_clutter: 0.35               # ours: run-to-run clutter from the snow layer
  snow_clutter_depth_m: 0.6        # ours: depth scale of that clutter
  severity_range: [0.4, 1.0]       # ours: per-run severity of rain/snow

calibration:               # src.sim.lgpr.calibration.DriftParams (thesis 5.4.2, 6.5.4: daily recalibration)
  gain_drift_std: 0.05             # ours: per-channel gain change day to day (not removed by mean-centring)
  bias_std_counts: 12.0            # ours: per-channel DC bias (removed by calibration)
  background_counts: 30.0          # ours: direct-coupling ringing in the first bins (removed by calibration)
  background_decay_m: 0.10         # ours
  background_drift: 0.10           # ours: relative daily change of that ringing
  time_zero_drift_bins: 0.25       # ours: thermal expansion shifts time zero (5.4.2)
  calibration_error_counts: 0.4    # ours: error of the recorded calibration mean

vehicle:                   # src.sim.lgpr.vehicle.VehicleParams (thesis 6.3.2 lanes, 6.5.1 platform)
  lane_width_m: 3.5                # ours: two-lane road, 'center' straddles the divider (6.3.2)
  wander_std_m: [0.10, 0.20]       # ours: human lateral wander std, drawn per run
  wander_length_m: 35.0            # ours: along-road scale of the wander
  cruise_speed_mps: [[urban, 9.0], [rural, 13.5], [highway, 22.0]]  # ours (5.5.2 drove 10-20 mph autonomously; humans faster)
  speed_variation: 0.05            # ours: slow cruise-speed variation
  start_speed_fraction: 0.55       # ours: rolling start, then accelerate
  accel_mps2: 1.2                  # ours
  decel_mps2: 2.0                  # ours
  lateral_accel_mps2: 2.0          # ours: curve speed limit (slow in curves)
  lane_hold_m: [30.0, 70.0]        # ours: 'changing' runs hold a lane this long (6.3.2)
  lane_change_m: [25.0, 40.0]      # ours: length of one smooth lane change
  roll_per_lateral_accel: 0.0087   # ours: body roll gradient (0.5 deg per m/s^2)
  pitch_per_accel: 0.005           # ours: body pitch gradient
  body_vibration_rad: 0.0025       # ours: suspension roll/pitch vibration std
  body_vibration_hz: 1.5           # ours: body mode frequency
  heave_std_m: 0.004               # ours: suspension heave std
  track_width_m: 1.48              # ours: Prius rear track (encoder geometry)

sensors:                   # src.sim.lgpr.vehicle.SensorParams (thesis 5.4.2, 5.7.1, 6.4.2, 6.5.2-6.5.3)
  gps_rate_hz: 100.0               # thesis 5.6.3: GPS at 100 Hz
  lgpr_rate_hz: 126.0              # thesis 5.4.1: 126 Hz sweeps
  imu_rate_hz: 100.0               # ours
  encoder_rate_hz: 100.0           # ours
  lgpr_start_delay_s: 0.25         # ours: LGPR stream starts after the GPS stream (frames stay inside its span)
  rtk_error_m: 0.02                # thesis 6.5.2: RTK accuracy ~2 cm
  rtk_error_highway_m: 0.02        # ours: thesis 6.5.2 has no base-station corrections on highways; raise to model that
  rtk_error_tau_s: 2.0             # ours: INS-smoothed error correlation time
  rtk_yaw_error_rad: 0.001         # ours
  velocity_noise_mps: 0.02         # ours
  rate_noise_rps: 0.001            # ours
  lgpr_gps_error_m: 1.2            # ours: horizontal RMS of the LGPR unit's uncorrected GPS; thesis 5.7.3: GPS "typically >1 m"
  lgpr_gps_error_tau_s: 40.0       # ours: slowly varying (atmosphere, ephemeris, multipath)
  lgpr_gps_error_max_m: 2.0        # ours: soft radial bound, the receiver's accuracy class; the localizers' wide search (+-2 m) covers it
  lgpr_gps_yaw_error_rad: 0.02     # ours
  encoder_scale_error: 0.004       # ours: per-wheel scale error (tyre radius)
  encoder_resolution_m: 0.01       # ours: hall-effect pole spacing (6.5.2)
  imu_accel_bias: 0.05             # ours
  imu_accel_noise: 0.03            # ours
  imu_gyro_bias: 0.002             # ours
  imu_gyro_noise: 0.003            # ours
  imu_yaw_error_rad: 0.005         # ours: magnetometer-aided absolute heading (5.4.3)
  odom_heading_blend_s: 30.0       # ours: odom.csv complementary filter time constant

routes:                    # src.sim.lgpr.routes.RouteParams (real road shapes: KITTI odometry 00, Karlsruhe)
  kitti_path: ""                   # empty: the real data folder's trajectories/KITTI_00_gt.txt (as paths.real_data_dir: $MAPLITE_REAL_DATA, else ../shared/data/real)
  origin_lon: 8.398                # ours: plausible Karlsruhe geo-reference of the KITTI start (not published)
  origin_lat: 49.012               # ours
  altitude_m: 115.0                # ours: Karlsruhe elevation; terrain modelled flat
  step_m: 0.25                     # ours: centreline resampling
  smoothing_m: 2.0                 # ours: removes pose jitter of the KITTI track
  min_separation_m: 25.0           # ours: routes (and each route with itself) never closer than this
  tile_spacing_m: 4000.0           # ours: full-size routes each on their own tile
  full_shape_scale: [[urban, 1.0], [rural, 1.6], [highway, 3.0]]  # ours: gentler curves on faster roads (full size)

catalogue:                 # src.sim.lgpr.runs.CatalogueParams (thesis 6.3, 6.4.1, Table 6.3)
  default_road_types: [urban, rural, highway, urban, rural, highway]  # ours: 6 routes
  default_route_length_m: 170.0    # ours: ~15-30 s per run at road speeds
  default_runs_per_weather: 2      # thesis 6.3.1: runs come in pairs per condition
  default_multilane_routes: [0, 1] # ours: routes that also get the Multi-lane Mapping runs (6.3.2)
  default_multilane_lanes: [left, center, right, changing]  # thesis 6.3.2
  full_scale: 0.1                  # ours: fraction of GROUNDED's 449 km for size=full (1.0 = real size, ~90 GB)
  full_highway_routes: 9           # ours: with 1 urban and 4 rural routes gives 108 runs in Table 6.3's split
  full_route_km: [[highway, 5.856], [urban, 2.933], [rural, 2.4]]  # derived from Table 6.3 (see runs.py)
