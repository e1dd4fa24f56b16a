# BEV semantic segmentation data (thesis 4.3.2): the BEV world's train/val/heldout maps
# (src/data/bev/frames.py format). Generated with `python simulate.py world=${data.world}` when root has no manifest.json.
_target_: src.learning.bev_segmentation.datamodule.BevDataModule
root: ${paths.data_dir}/bev_synth_osm
world: bev_osm              # ours: the world=bev maps + HD maps synthesised from real OSM networks as extra TRAIN maps
                            # (configs/world/bev_osm.yaml; val / held-out frames are world=bev's). Held-out Starnberg,
                            # overall / road / intersection / lane line: world=bev (data.root=data/bev_synth
                            # data.world=bev) 0.943 / 0.873 / 0.840 / 0.739; bev_osm, seeds 0 / 1 / 2: 0.960 / 0.875 /
                            # 0.934 / 0.759, 0.957 / 0.872 / 0.919 / 0.751, 0.953 / 0.881 / 0.886 / 0.696
generate_if_missing: true   # train.py's data step runs `simulate.py world=${data.world} world.root=${data.root}`
                            # if the manifest is missing (src/tasks/requirements.py; not a datamodule argument)
world_overrides: []         # extra simulate.py overrides for that run (e.g. [world.n_frames=8])
crop: null                  # ours: whole 256 x 256 frames (intersections need the context: +0.13 held-out
                            # intersection accuracy over 160-cell crops at equal cost); N = random N x N crops
batch_size: 2               # ours: 44 steps/epoch instead of 22 at the same cost (held-out, with model.dice_weight
                            # 0.5 on lane lines: lane line 0.650 -> 0.751, intersection 0.896 -> 0.867, overall 0.933 -> 0.930)
crops_per_epoch: 352        # ours: training items (frames or crops) drawn per epoch; 10 x 352 whole frames
                            # = ~10 min on 2 cores with the model's bf16 + NHWC steps (configs/model/bev_deeplab.yaml;
                            # 88 before those, in float32 on one thread), inside the 15 min CPU budget
oversample: null            # ours: {class: factor}: train frames whose labels contain the class are drawn factor x
                            # as often (only the Karlsruhe train map has intersections; 85 of 185 frames). Held-out,
                            # default model, {intersection: 3.0} (~63 % of drawn frames instead of ~46 %):
                            # overall 0.937, road 0.843, intersection 0.886, lane line 0.692 (default: 0.941 /
                            # 0.870 / 0.874 / 0.693): within the run-to-run swing, so off
# more distinct train frames at the same steps: `python simulate.py world=bev world.root=data/bev_synth_more
# world.sizes.default.drives.train=21` (562 train frames instead of 185, same val/heldout maps and seed; 11 CPU min),
# then data.root=data/bev_synth_more. Held-out on the standard world's Starnberg, model.ema_decay 0.99 (raw weights in
# brackets): 0.941 / 0.876 / 0.882 / 0.690 (0.943 / 0.852 / 0.915 / 0.674) vs the default's 0.939 / 0.860 / 0.875 /
# 0.702: within the run-to-run swing and needs its own 0.5 GB world, so off
val_batch_size: 2
limit_val: 16               # ours: whole validation frames scored per epoch (null: all)
limit_test: null            # null: every held-out frame
rotate: true                # random multiples of 90 deg (square crops)
flip: true                  # left-right mirror (y -> -y)
min_valid: 0.25             # ours: crops are redrawn (up to 8 times) until this fraction of cells has data
stats_frames: 64            # ours: train frames sampled for the channel mean/std and class frequencies
num_workers: 0
seed: ${oc.select:seed,0}
