# @package _global_
# Six-channel DeepLabv3 BEV segmenter (thesis 4.3.2; src/learning/bev_segmentation/deeplab.py,
# src/learning/bev_segmentation/module.py). `python train.py model=bev_deeplab` trains the CPU-sized
# default on the BEV world; `experiment=bev_deeplab_full` is the thesis-sized ResNet-101 on GPU.
defaults:
  - override /data: bev
  - override /trainer: cpu_bf16   # ours: bf16 autocast; float32 on CPUs without bf16 units (src/learning/precision.py)

model:
  _target_: src.learning.bev_segmentation.module.BevSegmentationModule
  name: bev_deeplab
  net:                        # src.learning.bev_segmentation.deeplab.BevDeepLab
    backbone: resnet18        # ours: CPU-sized; the thesis uses resnet101 (experiment=bev_deeplab_full)
    output_stride: 16         # ours: CPU-sized (DeepLabv3 at 8 = experiment=bev_deeplab_full); the decoder restores detail
    head_channels: 128        # ours: ASPP width (DeepLabv3: 256)
    atrous_rates: [6, 12, 18] # DeepLabv3's rates at output stride 16
    decoder: true             # ours: stride-4 + full-resolution decoder; lane lines are one 0.2 m cell wide
    aux: false
    weights_path: null        # a local torchvision checkpoint (COCO DeepLabV3 or ImageNet backbone); RGB filters -> R,G,B
  lr: 0.002                   # ours
  weight_decay: 1.0e-4        # ours
  schedule: cosine            # ours: cosine after a short warm-up (DeepLab: poly)
  warmup_frac: 0.05
  epochs: 10                  # ours: CPU-sized budget (the default trainer caps max_epochs at 10)
                              # the benchmarks score checkpoints/best.ckpt, the lowest val loss: epoch 4-5 of
                              # 0-9 here; the final epoch trades intersection for lane lines (experiments/README)
  class_weights: auto         # ours: frequency^-power weights (lane lines are ~1 % of the cells)
  class_weight_power: 0.5     # ours: held-out overall 0.922, road 0.84, lane line 0.63 (0.75: 0.906, 0.72, 0.75)
  dice_weight: 1.0           # ours: + dice_weight x soft Dice (mean over dice_classes); held-out Starnberg,
  dice_classes: [intersection, lane_line]  # 88 frames/epoch, batch 2 (overall / road / intersection / lane line):
                             #   no Dice (48 frames, batch 4): 0.930 / 0.819 / 0.921 / 0.473
                             #   0.5 on [lane_line]: 0.930 / 0.832 / 0.867 / 0.751 (batch 4: 0.933 / 0.824 / 0.896 / 0.650)
                             #   1.0 on [intersection, lane_line]: 0.941 / 0.870 / 0.874 / 0.693 (chosen)
                             #   1.5 on [intersection, lane_line]: 0.938 / 0.817 / 0.918 / 0.653
                             # ~46 % of Starnberg's lane-line cells are unpainted dash gaps (intensity = road):
                             # recall there 0.16 without Dice, 0.47-0.56 with it; painted cells 0.73 -> 0.85-0.89
  dice_class_weights: null   # ours: per-class factors on the Dice terms, aligned with dice_classes (null: all 1);
                              #   [1.5, 1.0]: 0.939 / 0.892 / 0.847 / 0.694 (more road, less intersection)
  ema_decay: 0.99            # ours: EMA of the weights (per step) is what validation, the checkpoint's export and the
                             # benchmark use (null = off: the last raw weights). Held-out, EMA vs the same run's raw weights:
                             #   default: 0.939 / 0.860 / 0.875 / 0.702 (raw 0.932 / 0.920 / 0.763 / 0.685) (chosen)
                             #   3x train drives (data.root=data/bev_synth_more, see configs/data/bev.yaml):
                             #     0.941 / 0.876 / 0.882 / 0.690 (raw 0.943 / 0.852 / 0.915 / 0.674)
                             #   3x train drives, data.crops_per_epoch=128 (12.8 CPU min):
                             #     0.944 / 0.897 / 0.862 / 0.721 (raw 0.918 / 0.962 / 0.672 / 0.637)
                             #   data.crops_per_epoch=128 (12.6 CPU min): 0.936 / 0.802 / 0.925 / 0.659 (raw 0.930 / 0.862 / 0.839 / 0.518)
                             # EMA - raw over these 4 runs: intersection +0.09, lane line +0.06 (road -0.04); validation is smooth from epoch 4
  aux_weight: 0.4             # torchvision's aux loss weight (used when net.aux)
  example_shape: [128, 128]   # replaced by the dataset's grid at setup (the exported ONNX input H, W)
  torch_threads: null         # ours: torch's default, every core (1 = one intra-op thread per process)
  channels_last: true         # ours: NHWC activations. Per default training step (batch 2, 256 x 256) on this
                              # project's AMX CPU: 1 thread fp32 1.00 s, bf16 0.59 s, bf16 + NHWC 0.41 s;
                              # 2 threads 0.55 / 0.32 / 0.25 s. The 4x faster step buys 4x the frames
                              # (data.crops_per_epoch 88 -> 352) in the same ~10 min. Held-out Starnberg, seeds
                              # 42 / 1 / 2 (overall / road / intersection / lane line, mIoU):
                              #   0.962 / 0.878 / 0.939 / 0.784, 0.820 (chosen run: the default seed)
                              #   0.964 / 0.892 / 0.930 / 0.827, 0.825;  0.962 / 0.909 / 0.899 / 0.819, 0.818
                              #   mean 0.963 / 0.893 / 0.922 / 0.810, 0.821; fp32 at 88 frames per epoch,
                              #   seeds 0 / 1 / 2: mean 0.957 / 0.876 / 0.913 / 0.735
                              # bf16 alone, 88 frames, 1 thread: 0.956 / 0.875 / 0.907 / 0.740 (as fp32);
                              # 176 frames, 1 thread, 3 seeds: mean 0.959 / 0.904 / 0.886 / 0.812, 0.804

monitor: val/loss
