"""The prior-bound experiment's two constructions on known answers (experiments/hdmap_prior_bound.py):
the ground truth moved by a displacement field, and the prior's widths scaled."""

import importlib.util
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from src.data.maps.sd_map import SDEdge, SDMap, SDNode
from src.estimators.hdmap_metrics import EvalGrid
from src.estimators.hdmap_model import LB, LINE, PORT_D, RB, HDMapModel

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("hdmap_prior_bound", ROOT / "experiments" / "hdmap_prior_bound.py")
bound = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bound)


def test_a_constant_field_moves_the_truth_by_its_displacement():
    grid = EvalGrid(np.zeros(2), (101, 101), 0.2)                 # 20 m square around the origin
    big = EvalGrid(np.zeros(2), (161, 161), 0.2)                  # grown by 6 m on every side
    cells = big.cells()
    truth = (np.abs(cells[..., 0]) <= 2.0) & (np.abs(cells[..., 1]) <= 1.0)   # a 4 x 2 m box
    shift = np.array([3.0, -1.4])
    moved = bound.moved_truth(SimpleNamespace(grid=grid), big, truth, lambda q: np.broadcast_to(shift, q.shape))
    c = grid.cells()
    want = (np.abs(c[..., 0] - shift[0]) <= 2.0 + 1e-9) & (np.abs(c[..., 1] - shift[1]) <= 1.0 + 1e-9)
    assert moved.shape == grid.shape and np.count_nonzero(moved) == np.count_nonzero(want) > 0
    np.testing.assert_array_equal(moved, want)
    # no displacement: the truth itself (on the smaller grid)
    same = bound.moved_truth(SimpleNamespace(grid=grid), big, truth, lambda q: np.zeros_like(q))
    assert np.count_nonzero(same) == np.count_nonzero(truth)


def test_a_smooth_field_is_inverted_not_applied_forwards():
    """Cell p takes the truth at q with q + d(q) = p, d varying with position."""
    grid = EvalGrid(np.zeros(2), (51, 51), 0.2)
    big = EvalGrid(np.zeros(2), (151, 151), 0.2)
    cells = big.cells()
    truth = cells[..., 0] >= 0.0                                  # a half-plane x >= 0
    field = lambda q: np.stack([0.1 * q[..., 0] + 1.0, np.zeros(q.shape[:-1])], axis=-1)   # q_x -> 1.1 q_x + 1
    moved = bound.moved_truth(SimpleNamespace(grid=grid), big, truth, field)
    c = grid.cells()
    # the half-plane's edge q_x = 0 lands at p_x = 1 (x < 0.9 or > 1.1 away from the edge's cells)
    assert np.all(moved[c[..., 0] > 1.1]) and not np.any(moved[c[..., 0] < 0.9])


def test_widened_scales_only_the_lateral_parameters():
    nodes = {0: SDNode(0, np.array([0.0, 0.0]), "terminal"), 1: SDNode(1, np.array([40.0, 0.0]), "terminal")}
    sd = SDMap(nodes, [SDEdge(0, 0, 1, np.array([[0.0, 0.0], [40.0, 0.0]]), lanes_forward=1, lanes_backward=1)])
    model = HDMapModel(sd)
    mean = np.where(model.ptype == RB, -3.5, np.where(model.ptype == LB, 3.5, 0.25))
    model = model.copy_values(mean, np.ones_like(mean))
    wide = bound.widened(model, 1.5)
    np.testing.assert_allclose(wide.mean[model.ptype == RB], -5.25)
    np.testing.assert_allclose(wide.mean[model.ptype == LB], 5.25)
    np.testing.assert_allclose(wide.mean[np.isin(model.ptype, [LINE, PORT_D])], 0.25)
    np.testing.assert_array_equal(model.mean, mean)               # the input is left as it was
