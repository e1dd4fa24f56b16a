# Checkpoints, learning-rate log and a rich progress bar. Two checkpoints in checkpoints/:
# - best.ckpt: the weights of the epoch with the lowest ${monitor} (model selection on the val split);
#   what the benchmarks score (src/learning/checkpoints.py).
# - last.ckpt: the latest epoch's weights and state, rewritten every epoch; resume with ckpt_path=.../last.ckpt.
# Two callbacks because Lightning's own save_last (2.6) rewrites last.ckpt only when the monitored
# checkpoint improves, so there "last" is the best epoch and a resume would restart from it.
# RunCheckpoint (src/learning/run_checkpoint.py) is ModelCheckpoint that also saves after a fit with no
# optimiser step (the SVM, fitted in closed form).
model_checkpoint:
  _target_: src.learning.run_checkpoint.RunCheckpoint
  dirpath: ${paths.output_dir}/checkpoints
  filename: best
  monitor: ${monitor}
  mode: min
  save_top_k: 1
  save_last: false
  enable_version_counter: false
  auto_insert_metric_name: false
last_checkpoint:
  _target_: src.learning.run_checkpoint.RunCheckpoint
  dirpath: ${paths.output_dir}/checkpoints
  filename: last
  monitor: null
  save_top_k: 1
  save_last: false
  enable_version_counter: false
  auto_insert_metric_name: false
rich_progress_bar:
  _target_: lightning.pytorch.callbacks.RichProgressBar
learning_rate_monitor:
  _target_: lightning.pytorch.callbacks.LearningRateMonitor
  logging_interval: epoch
