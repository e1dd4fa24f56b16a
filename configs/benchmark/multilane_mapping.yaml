# Multi-lane Mapping challenge (thesis 6.3.2): maps from left/center/right runs, targets the
# 'changing' runs, score Eq. 6.2 s = t_rmse + 10 theta_rmse. `python evaluate.py benchmark=multilane_mapping`
# (src/evaluation/grounded.py); the synthetic default dataset is generated when data.root has none.
_target_: src.evaluation.grounded.multilane_mapping
_convert_: all
name: multilane_mapping
dataset: ${data.root}
# lgpr_gps: the LGPR unit's own GPS (baseline) | files: {estimates_dir}/run_XXXX.csv (timestamp,x,y,yaw)
estimator: lgpr_gps
estimates_dir: null
output: ${paths.results_dir}/${benchmark.name}_${benchmark.estimator}.json
