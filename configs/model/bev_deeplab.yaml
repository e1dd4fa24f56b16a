# @package _global_
# Six-channel DeepLabv3 BEV segmenter (thesis 4.3.2; src/learning/bev_segmentation/deeplab.py,
# src/learning/bev_segmentation/module.py). `python train.py model=bev_deeplab` trains the CPU-sized
# default on the BEV world; `experiment=bev_deeplab_full` is the thesis-sized ResNet-101 on GPU.
# Measurements behind the "ours" values: experiments/README.md, "BEV segmenter: training measurements".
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
  epochs: 10                  # ours: CPU-sized budget (the default trainer caps max_epochs at 10); the
                              # benchmarks score checkpoints/best.ckpt, the lowest val loss
  class_weights: auto         # ours: frequency^-power weights (lane lines are ~1 % of the cells)
  class_weight_power: 0.5     # ours: the power of those weights
  dice_weight: 1.0            # ours: + dice_weight x soft Dice (mean over dice_classes)
  dice_classes: [intersection, lane_line]  # ours: the Dice term's classes (many lane-line cells are unpainted dash gaps)
  dice_class_weights: null    # ours: per-class factors on the Dice terms, aligned with dice_classes (null: all 1)
  ema_decay: 0.99             # ours: EMA of the weights (per step) is what validation, the checkpoint's export and
                              # the benchmark use (null = off: the last raw weights)
  aux_weight: 0.4             # torchvision's aux loss weight (used when net.aux)
  example_shape: [128, 128]   # replaced by the dataset's grid at setup (the exported ONNX input H, W)
  torch_threads: null         # ours: torch's default, every core (1 = one intra-op thread per process)
  channels_last: true         # ours: NHWC activations (a faster bf16 step on the CPU)

monitor: val/loss
