# python train.py model=<name> [data.root=...] [trainer=gpu] [experiment=...] [-m hparams_search=...]
defaults:
  - _self_
  - paths: default
  - hydra: default
  - data: grounded
  - world@synthetic: lgpr
  - model: lgprnet
  - trainer: default
  - logger: csv
  - callbacks: default
  - experiment: null
  - optional local: default

task_name: train
seed: 42
# resume from a Lightning checkpoint
ckpt_path: null
train: true
test: false
# metric the checkpoint callback and sweeps optimise
monitor: val/loss
