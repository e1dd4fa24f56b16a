# Thesis 4.4.3 / Table 4.2 and Fig. 4-6: vehicle trace accuracy and road-region IoU of the HD map
# after one intersection traversal, for Raw OSM, the MapLite Prior, MapLite 2.0 (ONNX segmenter ->
# distance transforms -> online estimator) and the Oracle (ground-truth labels -> the same
# estimator), on every sequence (one drive = one traversal, 10 s before to 5 s after, thesis
# 4.4.1) of the BEV world's val + heldout maps. `python evaluate.py benchmark=hdmap`
# (src/evaluation/hdmap.py). Fits the prior (`train.py model=maplite_prior`) and trains the
# segmenter (`train.py model=bev_deeplab`, for the maplite2 row) when their files are missing
# (src/tasks/requirements.py).
_target_: src.evaluation.hdmap.run_benchmark
_convert_: all
name: hdmap
data_root: ${paths.data_dir}/bev_synth_osm
splits: [val, heldout]    # never used to fit the prior or train the segmenter
maps: null                # null: every map of those splits
rows: [raw_osm, prior, maplite2, oracle]
prior: ${paths.data_dir}/maplite_prior.json
prior_train_overrides: [] # extra train.py overrides when the prior is fitted here (read by the evaluate task)
runs_dir: ${paths.log_dir}/train/runs
checkpoint: null          # null: ${benchmark.runs_dir}/bev_deeplab/checkpoints/best.ckpt (trained if missing)
train_overrides: []       # extra train.py overrides for that segmenter training run (read by the evaluate task)
threads: 1                # ONNX intra-op threads
estimator_config: ${paths.root_dir}/configs/estimator/hdmap.yaml   # HDMapEstimatorParams (defaults if absent)
estimator: {}             # overrides of estimator_config's values
corner_round: null        # ours (beyond the thesis): intersection-corner shape k (hdmap_render: 0 = the thesis's
                          #   straight chords, 1 = circular arcs); null = the prior file's value, which
                          #   `train.py model=maplite_prior` fits on the train maps; a prior file fitted before the
                          #   field existed reads as 0.
                          #   A prior file with the per-corner type (model.fit.corner_params) gives one k per
                          #   corner in Theta, estimated online; a number here forces one global k for every
                          #   corner (the model without that type, exactly as before it existed)
raw_osm_lane_width_m: 3.5 # thesis "a fixed nominal lane width" (ours: 3.5 m) x lanes per direction
swath_half_width_m: 15.0  # thesis "a 30 m swath around the vehicle": cells within 15 m of the driven path
eval_resolution_m: 0.2    # ours: metric raster cell (the BEV grid's finest cell)
delta_max_m: 10.0         # thesis 4.3.3: delta_max = 10 m (distance-transform clip)
figure_sequences: 3       # rows of hdmap_fig4_6.png
output_dir: ${paths.results_dir}
