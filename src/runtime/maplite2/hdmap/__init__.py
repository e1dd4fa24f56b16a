"""The SD-relative HD map model and everything done with it (thesis 4.3.1, 4.3.3): rendering, the MapLite
prior, fitting to ground truth, the online estimator, persistence and Lanelet2 export."""
