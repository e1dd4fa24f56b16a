# python train.py model=<name> [data.root=...] [trainer=gpu] [experiment=...] [-m hparams_search=...]
defaults:
  - paths: default
  - hydra: default
  - data: grounded
  - world@synthetic: lgpr
  - _self_
  - trainer: default
  - model: lgprnet          # after trainer: a model config may override /trainer (bev_deeplab: cpu_bf16)
  - logger: csv
  - callbacks: default
  - experiment: null
  - hparams_search: null
  - optional local: default

task_name: train
seed: 42
# resume from a Lightning checkpoint
ckpt_path: null
train: true
# only the data step (generate the dataset if missing, pack every run), no training
data_only: false
test: false
# metric the checkpoint callback and sweeps optimise
monitor: val/loss

# the synthetic default generated when data.root holds no runs.csv: the same dataset as
# `python simulate.py world=lgpr` (world seed 0, default size), whatever the training seed
size: default
synthetic:
  seed: 0
