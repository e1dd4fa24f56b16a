# CSV metrics in the run folder (the default: no account, no network).
csv:
  _target_: lightning.pytorch.loggers.csv_logs.CSVLogger
  save_dir: ${paths.output_dir}
  name: csv
