"""The prior-bound experiment's width hedging on a known answer (src.evaluation.hdmap_bound; its
moved ground truth is tested with the metrics, tests/hdmap/test_hdmap_metrics.py)."""

import numpy as np

from src.evaluation.hdmap_bound import widened
from src.maps.sd_map import SDEdge, SDMap, SDNode
from src.runtime.maplite2.hdmap.model import LB, LINE, PORT_D, RB, HDMapModel


def test_widened_scales_only_the_lateral_parameters():
    nodes = {0: SDNode(0, np.array([0.0, 0.0]), "terminal"), 1: SDNode(1, np.array([40.0, 0.0]), "terminal")}
    sd = SDMap(nodes, [SDEdge(0, 0, 1, np.array([[0.0, 0.0], [40.0, 0.0]]), lanes_forward=1, lanes_backward=1)])
    model = HDMapModel(sd)
    mean = np.where(model.ptype == RB, -3.5, np.where(model.ptype == LB, 3.5, 0.25))
    model = model.copy_values(mean, np.ones_like(mean))
    wide = widened(model, 1.5)
    np.testing.assert_allclose(wide.mean[model.ptype == RB], -5.25)
    np.testing.assert_allclose(wide.mean[model.ptype == LB], 5.25)
    np.testing.assert_allclose(wide.mean[np.isin(model.ptype, [LINE, PORT_D])], 0.25)
    np.testing.assert_array_equal(model.mean, mean)               # the input is left as it was
