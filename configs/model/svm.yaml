# @package _global_
# Linear SVM road classifier (thesis 3.3.2): LinearSVC on z, local variance, intensity, laser id,
# non-return flag; fitted once at the start of the single epoch. `python train.py model=svm`
defaults:
  - override /data: lidar

model:
  _target_: src.learning.road_segmentation.module.RoadSVMModule
  name: svm
  c: 0.1                # ours: LinearSVC regularisation (thesis gives none)
  max_samples: 400000   # ours: points the SVM is fitted on (random subset of the training scans)
  n_lasers: 64          # HDL-64 (3.3.2)
  window: ${data.window}
  seed: ${oc.select:seed,0}

data:
  max_points: 20000     # per training scan
