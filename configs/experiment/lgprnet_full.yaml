# @package _global_
# GPU-sized LGPRNet (thesis 5.6.3: full GoogLeNet widths, many more windows, AMP):
# python train.py experiment=lgprnet_full
defaults:
  - override /trainer: gpu    # 16-mixed precision (AMP)

model:
  width: 1.0                  # the thesis-sized network
  stem_width: 1.0
  conv1_stride: [1, 2]
  aux_hidden: 1024            # GoogLeNet's aux fc width
  dropout: 0.4
  aux_dropout: 0.7
  lr: 0.001
  torch_threads: null

data:
  batch_size: 256
  train_batches: 2000         # 512k fresh windows per epoch
  val_batches: 100
  test_batches: 200
  num_workers: 8

trainer:
  max_epochs: 40
