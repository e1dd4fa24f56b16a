# BEV semantic segmentation data (thesis 4.3.2): the BEV world's train/val/heldout maps
# (src/data/bev/frames.py format). Generated with `python simulate.py world=${data.world}` when root has no manifest.json.
_target_: src.learning.bev_segmentation.datamodule.BevDataModule
root: ${paths.data_dir}/bev_synth_osm
world: bev_osm              # ours: the world=bev maps + HD maps synthesised from real OSM networks as extra TRAIN maps
                            # (configs/world/bev_osm.yaml; val / held-out frames are world=bev's); measurements:
                            # experiments/README.md, "BEV data: design measurements"
generate_if_missing: true   # train.py's data step runs `simulate.py world=${data.world} world.root=${data.root}`
                            # if the manifest is missing (src/tasks/requirements.py; not a datamodule argument)
world_overrides: []         # extra simulate.py overrides for that run (e.g. [world.n_frames=8])
crop: null                  # ours: whole 256 x 256 frames (intersections need the context); N = random N x N crops
batch_size: 2               # ours: 44 steps/epoch instead of 22 at the same cost
crops_per_epoch: 352        # ours: training items (frames or crops) drawn per epoch (~10 min on 2 cores)
oversample: null            # ours: {class: factor}: train frames whose labels contain the class are drawn factor x
                            # as often (off: within the run-to-run swing; experiments/README.md, "BEV data: design
                            # measurements")
val_batch_size: 2
limit_val: 16               # ours: whole validation frames scored per epoch (null: all)
limit_test: null            # null: every held-out frame
rotate: true                # random multiples of 90 deg (square crops)
flip: true                  # left-right mirror (y -> -y)
min_valid: 0.25             # ours: crops are redrawn (up to 8 times) until this fraction of cells has data
stats_frames: 64            # ours: train frames sampled for the channel mean/std and class frequencies
num_workers: 0
seed: ${oc.select:seed,0}
