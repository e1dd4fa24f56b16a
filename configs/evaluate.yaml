# python evaluate.py benchmark=<name> [benchmark.estimator=files benchmark.estimates_dir=...] [data.root=...]
defaults:
  - _self_
  - paths: default
  - hydra: default
  - data: grounded
  - world@synthetic: lgpr
  - benchmark: localization_in_weather

task_name: evaluate
