# Localization in Weather benchmark, both LGPR localizers (thesis Table 5.1, Figs. 5-9, 5-11; 6.3.1):
# `python evaluate.py benchmark=weather`. Clear maps, causal runs along every test target run.
_target_: src.evaluation.weather.run_weather_benchmark
name: weather
routes: [5]              # test routes (configs/data/lgpr_windows.yaml routes.test)
target_weathers: [clear, snow, rain]
run_ids: null            # optional subset of target run ids (null: every target run on `routes`)
every: 2                 # localize every k-th LGPR frame (1: the sensor's 126 Hz)
max_frames: 0            # 0: whole run; > 0: at most this many localized frames per target run
# null: each localizer as configured (both "none": the fixes directly, as thesis 5.7.4 scores Table 5.1);
# ekf: both through the dual EKF of 5.4.3 on each target run's wheel encoders and IMU (read from `dataset`)
fusion: null
dataset: ${data.root}    # the GROUNDED dataset of the packed runs (odometry for fusion: ekf)
# LGPRNet ONNX file (written by `python export.py model=lgprnet ckpt_path=...`); null: the benchmark
# evaluates the correlation localizer only and says so in weather.json ("lgprnet": null + reason)
lgprnet_onnx: null      # e.g. benchmark.lgprnet_onnx=logs/train/runs/<time>/checkpoints/best.onnx
# lgprnet_<key>: the keys of LGPRNetConfig and LGPRNetRunConfig (src/runtime/lgpr/lgprnet_localizer.py,
# its tracker TrackerConfig in src/runtime/lgpr/tracking.py), which hold every other default
lgprnet_min_probability: 0.5    # the dataclass's value, here to be overridden from the command line
lgprnet_gate_m: [0.5, 0.25]     # ours: tracking gate (along, lateral) about the prediction; the correlation localizer's tracking region is +-0.25 m (null: off)
# ours: each window also with its frames moved by k/phases of the 0.44 m frame spacing, the most probable
# wins (src/runtime/lgpr/lgprnet_localizer.py: a target between two frames has no frame that sees its ground)
lgprnet_phases: 3
lgprnet_acquire_m: 2.0    # ours: from a GPS prior, search windows +-2 m along the track (the GPS error bound, sensors.lgpr_gps_error_max_m)
lgprnet_geometry: null    # null: the window constants stored in the ONNX metadata (n_window, length_m, ...)
correlation_config: ${paths.root_dir}/configs/estimator/lgpr_correlation.yaml
packed_dir: null         # null: ${data.packed_dir}/<name of data.root> (as `python train.py` packs it)
output_dir: ${paths.results_dir}
plots: true
