# Lightning Trainer: CPU-sized defaults, GPU when present.
_target_: lightning.pytorch.trainer.Trainer
default_root_dir: ${paths.output_dir}
accelerator: auto
devices: 1
min_epochs: 1
max_epochs: 10
precision: 32-true
check_val_every_n_epoch: 1
log_every_n_steps: 10
deterministic: true
