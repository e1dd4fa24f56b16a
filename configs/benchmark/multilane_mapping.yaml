# Multi-lane Mapping challenge (thesis 6.3.2): maps from left/center/right runs, targets the
# 'changing' runs, score Eq. 6.2 s = t_rmse + 10 theta_rmse.
name: multilane_mapping
estimator: lgpr_gps
estimates_dir: null
output: ${paths.results_dir}/${benchmark.name}_${benchmark.estimator}.json
