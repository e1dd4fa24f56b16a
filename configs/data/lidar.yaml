# Lidar road segmentation data (thesis 3.4.2): the synthetic world's splits, or real SemanticKITTI scans.
# `data.source=semantickitti` fine-tunes on train_scans and tests on test_scans.
_target_: src.learning.road_segmentation.datamodule.LidarDataModule
root: ${paths.data_dir}/lidar_synth
source: synthetic           # synthetic | semantickitti
generate_if_missing: true   # train.py's data step runs `simulate.py world=lidar world.root=${data.root}` if root
                            # has no split.csv (source=synthetic; src/tasks/requirements.py, not a datamodule argument)
max_points: 30000           # ours: points drawn per training scan per step (CPU-sized)
window: [1, 9]              # ours: rings x columns of the local-variance neighbourhood (3.3.2)
limit_train: null
limit_val: null
limit_test: null
semantickitti_dir: ${paths.real_data_dir}/lidar_semantickitti
train_scans: ["000000"]
val_scans: ["000000"]
test_scans: ["000001"]
num_workers: 0
seed: ${oc.select:seed,0}
