# python simulate.py world=lgpr [size=full] [seed=...] [world.root=...]
defaults:
  - _self_
  - paths: default
  - hydra: default
  - world: lgpr

task_name: simulate
# dataset size preset of the world: default (CPU-sized embedded default) or full
size: default
seed: 0
