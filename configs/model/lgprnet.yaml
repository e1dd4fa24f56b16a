# LGPRNet (thesis 5.6.2). The network itself lands with issue #3; until then train.py runs the
# data step (generate + pack GROUNDED) and stops. Values below are the thesis's.
name: lgprnet
num_frames: 10        # N_F map frames per window (5.6.2)
num_channels: 11      # N_C LGPR channels (5.4.1)
num_depth_bins: 369   # N_D depth bins (5.4.1)
window_length_m: 3.5  # window length, thesis optimum (Fig. 5-11)
loss_weights: [0.5, 0.25, 0.25]  # main, aux1, aux2 (5.6.3)
