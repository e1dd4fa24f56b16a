"""The online structured HD map estimator of MapLite 2.0 (thesis 4.3.3, "Belief Update").

``HDMapEstimator`` (estimator.py) runs the per-frame belief update of an HD map model from the
frame's distance transforms; params.py holds its tunables (configs/estimator/hdmap.yaml),
fields.py samples the frame's fields and problems.py holds the knot, port and corner problems it
solves. The design of each cost term and the measurements behind it are in experiments/README.md,
"HD map estimator: design measurements".
"""

from src.runtime.maplite2.hdmap.estimator.estimator import HDMapEstimator, UpdateReport
from src.runtime.maplite2.hdmap.estimator.fields import CLASSES
from src.runtime.maplite2.hdmap.estimator.params import HDMapEstimatorParams, load_estimator_params

__all__ = ["CLASSES", "HDMapEstimator", "HDMapEstimatorParams", "UpdateReport", "load_estimator_params"]
