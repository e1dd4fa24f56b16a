# python evaluate.py benchmark=<name> [benchmark.estimator=files benchmark.estimates_dir=...] [data.root=...]
# configs/benchmark/<name>.yaml names its entry function in src/evaluation (_target_); its other keys are
# that function's arguments. src/tasks/evaluate.py builds the inputs it reads when missing, then calls it.
defaults:
  - paths: default
  - hydra: default
  - data: grounded
  - world@synthetic: lgpr
  - _self_
  - benchmark: localization_in_weather

task_name: evaluate

# the synthetic default generated when data.root holds no runs.csv: the same dataset as
# `python simulate.py world=lgpr` (world seed 0, default size), whatever the training seed
size: default
synthetic:
  seed: 0
