"""Lidar road-segmentation data (thesis 3.3.2, 3.4.2): scans, labels, readers, range images.

- ``scan``: the ``Scan`` every reader returns and the road mapping: road = SemanticKITTI
  {40 road, 44 parking, 60 lane-marking}; every other class (sidewalk 48, other-ground 49,
  terrain 72, vegetation 70, vehicles, buildings, ...) is not road; 0 unlabelled and 1 outlier
  are unknown and not scored. The synthetic world writes the same class ids.
- ``semantickitti``: real ``.bin`` + ``.label`` scans (rings and non-returns recovered).
- ``pcd`` / ``labels``: the synthetic world's organised PCD scans and SemanticKITTI label files.
- ``range_image``: rings and non-returns of an unorganised scan, recovered from the point angles.
(The torch dataset and datamodule are in src.learning.road_segmentation; Table 3.1's metrics in
src.evaluation.metrics.road_segmentation.)
Malformed files raise ``LidarFormatError`` naming the file.
"""
