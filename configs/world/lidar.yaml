# The synthetic lidar world (thesis 3.3.2, 3.4.2): HDL-64-like scans of rural and
# suburban roads as organised PCD + SemanticKITTI .label files + split.csv.
# `python simulate.py world=lidar [world.overwrite=true] [world.n_test=100]`
# Values are the defaults of src.sim.lidar.scene.SceneParams / src.sim.lidar.sensor.SensorParams
# (tests/test_config_defaults.py checks it) and of src.sim.lidar.dataset.generate_dataset's arguments
# ("ours": the thesis gives no value).
_target_: src.sim.lidar.dataset.generate_dataset
_convert_: all
root: ${paths.data_dir}/lidar_synth
n_train: 40        # ours: CPU-sized
n_val: 10
n_test: 50         # ours: at least 50 synthetic test scans (the thesis used 500 real ones, 3.4.2)
seed: ${seed}
workers: 2
overwrite: false
progress: true
sensor:            # SensorParams
  n_lasers: 64                 # HDL-64E (3.3.2)
  n_columns: 2048              # ours: 131k rays per revolution (~130k points at 10 Hz)
  mount_height_m: 1.73         # ours: KITTI's lidar height
  min_range_m: 2.5             # ours: closer returns are non-returns ("too close", 3.3.2)
  max_range_m: 120.0           # HDL-64E range ("too far", 3.3.2)
  elevation_error_deg: 0.05    # ours: per-laser calibration error
  gain_std: 0.15               # ours: per-laser intensity gain spread (3.3.2 "systemic bias between the transmitters")
  bias_std: 0.04               # ours: per-laser intensity offset
  intensity_noise: 0.03        # ours
  range_noise_m: [0.01, 0.03]  # ours: per-laser range noise std
  dropout_range_m: 70.0        # ours: dark surfaces far away do not return
scene:             # SceneParams
  road_width_m: [5.5, 7.5]     # ours
  shoulder_m: [0.3, 1.5]       # ours: gravel shoulders (rural)
  curb_height_m: [0.10, 0.17]  # ours: curbs (suburban)
  grade: 0.06                  # ours: slopes up to 6 %
  grass_height_m: [0.05, 0.30] # ours
  cars: [0, 8]                 # ours: parked / oncoming vehicles
