"""Lidar road segmentation (thesis 3.3.2, 3.4.2): linear SVM, PointNet, SparseConvNet, their module and data."""
