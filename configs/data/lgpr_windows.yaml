# LGPRNet windows from packed GROUNDED runs (src/learning/lgprnet/datamodule.py; thesis 5.6.1, 5.6.3, Table A.1).
# Selected by model=lgprnet. The GROUNDED keys (root, packed_dir, kinds, generate_if_missing) come
# from data/grounded.yaml; `python train.py` runs the GROUNDED data step first (generate if missing + pack,
# src/tasks/data.py), which alone reads generate_if_missing; the datamodule reads the packed runs.
defaults:
  - grounded
  - _self_

_target_: src.learning.lgprnet.datamodule.LGPRWindowDataModule
# routes split with no geographic overlap (Table A.1 spirit); the 6 default synthetic routes
routes:
  train: [0, 1, 2, 3]
  val: [4]
  test: [5]
geometry: ${model.geometry} # window constants belong to the trained model (stored in its ONNX)
miss_fraction: 0.25         # ours: windows placed off the target (in-window output, beyond 5.6.2)
miss_margin_m: [0.5, 3.5]   # ours: gap between a missed target and the window's edge
array_offset_m: 1.10        # LGPR array behind the rear axle (calibration vehicle_to_lgpr)
pairs_per_batch: 8          # ours: map/target pairs each batch draws from (fewer gathers: >5k samples/s)
batch_size: 64
train_batches: 100          # batches per epoch, fresh every epoch (5.6.3 samples 100k per run; CPU-sized)
val_batches: 8
test_batches: 32
num_workers: 0
seed: ${seed}
