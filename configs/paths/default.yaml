# Where things live. root_dir is the repository (entry points export MAPLITE_ROOT); every other
# path derives from it, so a user can move data/logs with one override (e.g. paths.data_dir=/ssd).
root_dir: ${oc.env:MAPLITE_ROOT,.}
data_dir: ${paths.root_dir}/data
# the real fixture data (maps, scans, GPR line, KITTI drive) outside the repository; code outside
# Hydra follows the same rule (src/utils/paths.py: real_data_dir)
real_data_dir: ${oc.env:MAPLITE_REAL_DATA,${paths.root_dir}/../shared/data/real}
cache_dir: ${paths.root_dir}/data/cache
log_dir: ${paths.root_dir}/logs
results_dir: ${paths.root_dir}/experiments/results
# the run's own folder, created by Hydra
output_dir: ${hydra:runtime.output_dir}
