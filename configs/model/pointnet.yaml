# @package _global_
# PointNet road segmentation (thesis 3.4.2, Qi et al. 2017). `python train.py model=pointnet`
defaults:
  - override /data: lidar

model:
  _target_: src.learning.road_segmentation.module.RoadNetModule
  name: pointnet
  arch: pointnet
  lr: 0.002             # ours
  weight_decay: 1.0e-4  # ours
  window: ${data.window}
  n_lasers: 64
  epochs: 8             # ours: CPU-sized training budget
  net:                  # src.learning.road_segmentation.pointnet.PointNetSeg
    local_widths: [64, 64]
    global_widths: [128, 256]
    head_widths: [128, 64]

data:
  max_points: 16384     # ours: points per training step (PointNet's usual sample size)
