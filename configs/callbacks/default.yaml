# Checkpointing (resumable with ckpt_path=...), learning-rate log and a rich progress bar.
model_checkpoint:
  _target_: lightning.pytorch.callbacks.ModelCheckpoint
  dirpath: ${paths.output_dir}/checkpoints
  filename: "epoch_{epoch:03d}"
  monitor: ${monitor}
  mode: min
  save_last: true
  auto_insert_metric_name: false
rich_progress_bar:
  _target_: lightning.pytorch.callbacks.RichProgressBar
learning_rate_monitor:
  _target_: lightning.pytorch.callbacks.LearningRateMonitor
  logging_interval: epoch
