# The GROUNDED dataset (thesis ch. 6, layout in src/data/grounded/layout.py).
# Point it at the real dataset with data.root=/path/to/GROUNDED (the folder holding runs.csv).
root: ${paths.data_dir}/grounded_synth
# packed memory-mapped frames + pose tables (src/data/grounded/packer.py); kept outside root,
# which may be a read-only copy of the real dataset
packed_dir: ${paths.cache_dir}/grounded_packed
# which LGPR frame files to pack: gmr (calibration mean removed, thesis 6.5.4) and/or raw
kinds: [gmr]
# when root holds no runs.csv, generate the synthetic default there (configs/world/lgpr.yaml)
generate_if_missing: true
