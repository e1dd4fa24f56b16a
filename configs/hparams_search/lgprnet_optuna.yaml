# @package _global_
# Optuna sweep of LGPRNet (thesis 5.6.3): python train.py -m hparams_search=lgprnet_optuna
# Needs hydra-optuna-sweeper. Each trial returns `monitor` (val/loss) from src/tasks/train.py.
defaults:
  - override /hydra/sweeper: optuna

monitor: val/loss

hydra:
  mode: MULTIRUN
  sweeper:
    _target_: hydra_plugins.hydra_optuna_sweeper.optuna_sweeper.OptunaSweeper
    storage: null
    study_name: lgprnet
    n_jobs: 1
    direction: minimize
    n_trials: 20
    sampler:
      _target_: optuna.samplers.TPESampler
      seed: ${seed}
      n_startup_trials: 8
    params:
      model.lr: interval(0.0003, 0.01)
      model.width: choice(0.0625, 0.125, 0.25)
      model.in_window_weight: interval(0.1, 1.0)
      model.dropout: interval(0.0, 0.5)
      model.geometry.length_m: choice(2.5, 3.5, 4.5)
