# Thesis 4.4.2 / Fig. 4-5: overall and per-class accuracy (row-normalised confusion) of the BEV
# segmenter on every frame of the BEV world's held-out map, run through the ONNX runtime segmenter.
# `python evaluate.py benchmark=bev_segmentation` (src/evaluation/bev_segmentation.py). Trains
# `train.py model=bev_deeplab` into ${benchmark.runs_dir}/bev_deeplab when the checkpoint is missing
# (src/tasks/requirements.py).
_target_: src.evaluation.bev_segmentation.run_benchmark
_convert_: all
name: bev_segmentation
data_root: ${paths.data_dir}/bev_synth_osm
runs_dir: ${paths.log_dir}/train/runs
checkpoint: null          # null: ${benchmark.runs_dir}/bev_deeplab/checkpoints/best.ckpt (trained if missing)
train_overrides: []       # extra train.py overrides for that training run (read by the evaluate task)
limit_frames: null        # null: every frame of the held-out map
threads: 1                # ONNX intra-op threads (runtime per frame is reported)
figure_frame: null        # frame drawn in bev_segmentation_frame.png; null: the middle one
calibrate: true           # ours: also score per-class log-prior shifts fitted on the val map for balanced accuracy
                          #   (src/runtime/maplite2/segmentation/decision.py; reported as "calibrated"; the pipeline runs the argmax)
delta_max_m: 10.0         # thesis 4.3.3: delta_max = 10 m (distance-transform clip in the figure)
output_dir: ${paths.results_dir}
