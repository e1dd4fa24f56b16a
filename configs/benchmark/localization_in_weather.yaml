# Localization in Weather challenge (thesis 6.3.1): clear maps, targets in clear/rain/snow,
# score Eq. 6.1 s = t_lat + 0.1 t_long + 10 theta_rmse. `python evaluate.py benchmark=localization_in_weather`
# (src/evaluation/grounded.py); the synthetic default dataset is generated when data.root has none.
_target_: src.evaluation.grounded.localization_in_weather
_convert_: all
name: localization_in_weather
dataset: ${data.root}
# lgpr_gps: the LGPR unit's own GPS (baseline) | files: {estimates_dir}/run_XXXX.csv (timestamp,x,y,yaw)
estimator: lgpr_gps
estimates_dir: null
target_weathers: [clear, rain, snow]
output: ${paths.results_dir}/${benchmark.name}_${benchmark.estimator}.json
