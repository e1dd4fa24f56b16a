# Localization in Weather challenge (thesis 6.3.1): clear maps, targets in clear/rain/snow,
# score Eq. 6.1 s = t_lat + 0.1 t_long + 10 theta_rmse.
name: localization_in_weather
# lgpr_gps: the LGPR unit's own GPS (baseline) | files: {estimates_dir}/run_XXXX.csv (timestamp,x,y,yaw)
estimator: lgpr_gps
estimates_dir: null
target_weathers: [clear, rain, snow]
output: ${paths.results_dir}/${benchmark.name}_${benchmark.estimator}.json
