# @package _global_
# LGPRNet (thesis 5.6.2, Fig. 5-7; src/learning/lgprnet/net.py, src/learning/lgprnet/module.py).
# Selecting it also selects the LGPRNet window data (configs/data/lgpr_windows.yaml). The values are
# LGPRNetModule's defaults (tests/test_config_defaults.py lists the few switched on here).
defaults:
  - /data/lgpr_windows@data

model:
  _target_: src.learning.lgprnet.module.LGPRNetModule
  name: lgprnet
  geometry:
    n_window: 9             # N_W map frames; N_F = N_W + 1 = 10 with the target (5.6.2)
    length_m: 3.5           # window length, thesis optimum (Fig. 5-11)
    array_width_m: 1.52     # LGPR array width: lateral label 0..1 = -50%..+50% overlap (5.6.2)
    rot_range_rad: 0.05     # ours: rotation label 0..1 spans +-0.05 rad (the dataset's spread, 5.6.2)
    input_scale: 0.03125    # ours: int8 GMR counts * 1/32
  num_channels: 11          # N_C LGPR channels (5.4.1)
  num_depth_bins: 369       # N_D depth bins (5.4.1)
  width: 0.125              # ours: channel multiplier of the GoogLeNet widths; 1.0 = thesis size (experiment=lgprnet_full)
  stem_width: 0.5           # ours: conv1/conv2 width multiplier; the stem compares the target with all 9 frames
  conv1_stride: [1, 3]      # ours: conv1 stride (channels, depth bins); thesis-sized [1, 2]
  pairing_shifts: [0]       # ours: target x frame products (Eq. 5.1 terms) fed to conv1 with the frames ([-1, 0, 1]: also at +-1 channel lateral shifts; [] = thesis input only)
  # ours, beyond the thesis: Eq. 5.1 of the target against every window frame at lateral shifts of
  # -4..4 channels in half-channel steps (+-0.55 m) and depth stretches up to 9% either way (rain
  # stretches frames by 3-8%, 5.7.4), through a corr_hidden MLP into the main fc ([] = off)
  corr_shifts: [-4.0, -3.5, -3.0, -2.5, -2.0, -1.5, -1.0, -0.5, 0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0]
  corr_stretches: [0.917, 0.943, 0.971, 1.0, 1.03, 1.06, 1.09]
  corr_hidden: 128
  # ours: false = the lateral output is the correlation peak (sub-channel), the fc refines longitudinal,
  # rotation and in-window only; on held-out windows the fc's lateral offset added error (src/learning/lgprnet/net.py)
  lateral_refine: false
  aux_hidden: 64            # aux head fc width (GoogLeNet: 1024)
  dropout: 0.1              # ours (GoogLeNet: 0.4)
  aux_dropout: 0.1          # ours (GoogLeNet: 0.7)
  loss_weights: [0.5, 0.25, 0.25]    # main, aux1, aux2 (5.6.3)
  pose_weights: [0.1, 1.0, 10.0]     # longitudinal, lateral, rotation: Eq. 6.1
  in_window_weight: 0.5     # ours: BCE weight of the in-window output
  lr: 0.003                 # ours (experiment=lgprnet_full: 0.001)
  weight_decay: 0.0001
  torch_threads: 1          # ours: one intra-op thread trains 3x faster on a shared 2-core CPU; null = torch default

