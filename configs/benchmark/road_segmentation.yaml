# Thesis Table 3.1 (3.4.2): precision, recall, F1, accuracy, runtime per scan of the linear SVM,
# SparseConvNet and PointNet on the synthetic test split and on real SemanticKITTI scan 000001
# (zero-shot, and after fine-tuning on scan 000000). `python evaluate.py benchmark=road_segmentation`
# (or `python experiments/road_segmentation.py`; src/evaluation/road_segmentation.py). Writes the lidar
# world at data_root and trains a model with `train.py model=<name>` into ${benchmark.runs_dir}/road_<name>
# when they are missing (src/tasks/requirements.py).
_target_: src.evaluation.road_segmentation.run_benchmark
_convert_: all
name: road_segmentation
models: [svm, sparseconv, pointnet]
data_root: ${paths.data_dir}/lidar_synth
runs_dir: ${paths.log_dir}/train/runs
checkpoints:                 # null: ${benchmark.runs_dir}/road_<model>/checkpoints/best.ckpt (trained if missing)
  svm: null
  sparseconv: null
  pointnet: null
semantickitti_dir: ${paths.real_data_dir}/lidar_semantickitti
finetune_scan: "000000"
test_scan: "000001"
finetune:
  steps: {pointnet: 150, sparseconv: 40}   # ours: optimiser steps on the fine-tuning scan
  lr: {pointnet: 1.0e-3, sparseconv: 1.0e-3}
  max_points: {pointnet: 16384, sparseconv: 60000}
limit_test_scans: null       # null: the whole synthetic test split (50 scans by default)
threads: 1                   # runtime per scan on one core (ONNX intra-op threads, torch threads)
figure_model: null           # null: the best fine-tuned model
output_dir: ${paths.results_dir}
