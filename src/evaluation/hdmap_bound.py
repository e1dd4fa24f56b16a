"""Width hedging of the MapLite prior, for the prior-bound experiment (thesis 4.3.3, Table 4.2).

experiments/hdmap_prior_bound.py asks how much of the hdmap benchmark's prior row a prior placed
on the SD map could recover; one family it tries is the prior with every lateral width scaled,
since wider roads hedge against the SD map's unknown offset. The other bound it reports, the
ground truth moved by the SD map's error field, is ``moved_ground_truth`` in
src.evaluation.metrics.hdmap.
"""

from __future__ import annotations

import numpy as np

from src.runtime.maplite2.hdmap.model import LB, PORT_L, PORT_R, RB

LATERAL_TYPES = (RB, LB, PORT_R, PORT_L)   # boundary offsets and port half-widths


def widened(model, scale: float):
    """The model with its lateral parameters (boundary offsets, port half-widths) multiplied by ``scale``."""
    mean = model.mean.copy()
    mean[np.isin(model.ptype, LATERAL_TYPES)] *= scale
    return model.copy_values(mean, model.var)
