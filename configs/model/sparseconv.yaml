# @package _global_
# Submanifold sparse U-Net (thesis 3.4.2, SparseConvNet [38]) with spconv. `python train.py model=sparseconv`
defaults:
  - override /data: lidar

model:
  _target_: src.learning.road_segmentation.module.RoadNetModule
  name: sparseconv
  arch: sparseconv
  lr: 0.003             # ours
  weight_decay: 1.0e-4  # ours
  window: ${data.window}
  n_lasers: 64
  epochs: 4             # ours: CPU-sized training budget
  net:                  # src.learning.road_segmentation.sparseconv_unet.SparseConvUNet
    widths: [16, 32, 64]
    voxel_size: 0.3     # ours: m
    extent: [76.8, 76.8, 4.8]   # ours: +- m around the sensor (x, y, z)

data:
  max_points: 60000     # ours: points per training scan (voxelised)
