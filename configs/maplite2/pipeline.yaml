# The car-side MapLite 2.0 pipeline (thesis 4.3, Fig. 4-2; src/runtime/maplite2/pipeline.py):
# BEV projection -> SDT channel -> ONNX segmenter -> class distance transforms -> estimator.
# Read by src.runtime.maplite2.pipeline.load_pipeline_params(cfg, root=<repo root>).

grid_m: 51.2                 # ours (as the BEV world, configs/world/bev): a 51.2 m square centred on the vehicle
resolutions: [0.2, 0.4, 0.8] # thesis 4.3.2 "several resolutions"; finest 0.2 m = the output grid
accumulate_s: 4.0            # thesis 4.3.2 / 4.4.1: lidar accumulated over four seconds per frame
max_scans: 40                # thesis 4.4.1: four seconds at 10 Hz
sdt_clip_m: 20.0             # the SDT channel's clip the segmenter was trained with (src/sim/bev/world.py FrameParams)
estimator_config: configs/estimator/hdmap.yaml   # the estimator's tunables (delta_max also clips the DTs)
estimator: {}                # overrides of estimator_config's keys
