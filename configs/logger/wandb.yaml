# Weights & Biases, offline unless the user logs in and sets logger.wandb.offline=false.
wandb:
  _target_: lightning.pytorch.loggers.wandb.WandbLogger
  save_dir: ${paths.output_dir}
  project: maplite
  name: ${task_name}
  offline: true
  log_model: false
