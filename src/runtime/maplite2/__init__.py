"""MapLite 2.0 (thesis 4.3, Fig. 4-2): BEV projection, BEV segmentation, distance transforms, the HD map
model and its online estimator, and the car-side pipeline."""
