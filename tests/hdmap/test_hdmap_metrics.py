"""Known answers of the Table 4.2 metrics (src.evaluation.metrics.hdmap): a perfect map, a map shifted
by half a road width, the swath that keeps far-away road out of the IoU, and the ground truth moved
by a displacement field."""

import numpy as np
import pytest

from src.evaluation.metrics.hdmap import (
    EvalGrid,
    SequenceScorer,
    moved_ground_truth,
    road_iou,
    swath_mask,
    trace_accuracy,
)

W = 7.0          # road width
L = 100.0        # road (and path) from x = 0 to x = L


def box(x0, x1, y0, y1):
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], float)


def scorer(truth_rings, path, half_width=15.0, res=0.2):
    grid = EvalGrid.around(path, half_width + 0.4, res)
    return SequenceScorer(grid, grid.fill(truth_rings), swath_mask(grid, path, half_width), np.asarray(path, float))


ROAD = [box(0, L, -W / 2, W / 2)]
RIGHT_LANE_PATH = np.array([[0.5, -W / 4], [L - 0.5, -W / 4]])   # inside the road: no cell-edge ties


def test_perfect_map_scores_one():
    s = scorer(ROAD, RIGHT_LANE_PATH)
    out = s.score(ROAD)
    assert out["trace_accuracy"] == 1.0
    assert out["iou"] == 1.0


def test_map_shifted_by_half_a_road_width():
    s = scorer(ROAD, RIGHT_LANE_PATH)
    left = s.score([box(0, L, 0.0, W)])          # the whole road moved left: the right lane is off it
    right = s.score([box(0, L, -W, 0.0)])        # moved right: the driven lane is still covered
    # overlap W/2 of a union 3W/2 across the road, over the same length (+- one 0.2 m cell row of 3.5 m)
    assert left["iou"] == pytest.approx(1 / 3, abs=0.02)
    assert right["iou"] == pytest.approx(1 / 3, abs=0.02)
    assert left["trace_accuracy"] == 0.0
    assert right["trace_accuracy"] == 1.0


def test_partial_trace():
    s = scorer(ROAD, RIGHT_LANE_PATH)
    out = s.score([box(0, 0.25 * L, -W / 2, W / 2)])   # a quarter of the road, the path's first quarter
    assert out["trace_accuracy"] == pytest.approx(0.25, abs=0.01)
    assert out["iou"] == pytest.approx(0.25, abs=0.01)


def test_swath_excludes_far_away_road():
    far = box(0, L, 60.0, 60.0 + W)                     # a parallel road 60 m away, beyond the 15 m swath
    grid = EvalGrid.around(np.array([[0, -10.0], [L, 80.0]]), 1.0, 0.2)   # a grid that holds both roads
    both, near = grid.fill(ROAD + [far]), grid.fill(ROAD)
    swath = swath_mask(grid, RIGHT_LANE_PATH, 15.0)
    assert not (swath & grid.fill([far])).any()
    assert road_iou(near, both, swath) == 1.0           # missing the far road costs nothing
    assert road_iou(both, near, swath) == 1.0           # an extra far road costs nothing either
    assert road_iou(both, near, np.ones_like(swath)) == pytest.approx(0.5, abs=0.01)   # it would without the swath


def test_swath_is_the_band_around_the_path():
    grid = EvalGrid.around(RIGHT_LANE_PATH, 20.0, 0.5)
    sw = swath_mask(grid, RIGHT_LANE_PATH, 10.0)
    cells = grid.cells()
    y = cells[..., 1] + W / 4
    inner = (cells[..., 0] >= 0) & (cells[..., 0] <= L)
    assert sw[inner & (np.abs(y) < 9.9)].all()
    assert not sw[inner & (np.abs(y) > 10.1)].any()
    # caps: a disc at each end
    far_end = np.hypot(cells[..., 0] - L, y)
    assert not sw[(cells[..., 0] > L) & (far_end > 10.1)].any()


def test_ground_truth_from_the_hd_map(straight_road):
    """The HD map's own lane polygons score 1 against its raster (ground_truth_mask)."""
    path = np.array([[-40.0, -5.2], [40.0, -5.2]])   # the right lane
    s = SequenceScorer.build(straight_road, path, half_width=15.0, resolution=0.2)
    lanes = [ln.polygon() for ln in straight_road.lanes.values()]
    assert s.score(lanes) == {"trace_accuracy": 1.0, "iou": 1.0}
    shifted = [p + (0.0, 10.25 / 2) for p in lanes]      # half the 10.25 m road width to the left
    out = s.score(shifted)
    assert out["trace_accuracy"] == 0.0
    assert out["iou"] == pytest.approx(1 / 3, abs=0.02)


def test_ground_truth_moved_by_a_constant_field_is_the_shifted_map(straight_road):
    """A constant displacement moves the truth rigidly: the same cells as its lanes drawn shifted."""
    path = np.array([[-40.0, -5.2], [40.0, -5.2]])
    s = SequenceScorer.build(straight_road, path, half_width=15.0, resolution=0.2)
    lanes = [ln.polygon() for ln in straight_road.lanes.values()]
    shift = np.array([0.6, 5.2])                       # whole cells, so both drawings sample alike
    moved = moved_ground_truth(straight_road, s.grid, lambda q: np.broadcast_to(shift, q.shape))
    drawn = s.mask([p + shift for p in lanes])
    assert np.count_nonzero(moved) > 10_000
    assert np.count_nonzero(moved != drawn) <= 0.002 * moved.size          # cell-centre ties on the edges only
    out = s.score_mask(moved)
    assert out["trace_accuracy"] == 0.0 and out["iou"] == pytest.approx(s.score([p + shift for p in lanes])["iou"],
                                                                         abs=0.005)
    still = moved_ground_truth(straight_road, s.grid, lambda q: np.zeros_like(q))
    np.testing.assert_array_equal(still, s.truth)     # no displacement: the truth itself


def test_ground_truth_moved_by_a_varying_field_is_inverted(straight_road):
    """Cell p takes the truth at q with q + d(q) = p: with d(q) = (0, 0.3 q_y + 2) a road edge at y_e
    lands at 1.3 y_e + 2 (reading the truth at p - d(p) instead would put it at (y_e + 2) / 0.7)."""
    path = np.array([[-40.0, 0.0], [40.0, 0.0]])
    s = SequenceScorer.build(straight_road, path, half_width=15.0, resolution=0.2)
    field = lambda q: np.stack([np.zeros(q.shape[:-1]), 0.3 * q[..., 1] + 2.0], axis=-1)
    moved = moved_ground_truth(straight_road, s.grid, field)
    y = s.grid.cells()[..., 1]                                         # grid rows run along x, columns along y
    lo, hi = y[s.truth].min() - 0.1, y[s.truth].max() + 0.1            # the road's edges across (cell-centre bounds)
    along = s.truth.any(axis=1)[:, None]                              # rows (x) the road covers
    want = along & (y >= 1.3 * lo + 2.0 + 0.3) & (y <= 1.3 * hi + 2.0 - 0.3)   # inside the moved road
    away = (y < 1.3 * lo + 2.0 - 0.3) | (y > 1.3 * hi + 2.0 + 0.3)
    assert (hi + 2.0) / 0.7 > 1.3 * hi + 2.0 + 1.0                     # the two readings differ by > 1 m there
    assert np.count_nonzero(want) > 10_000
    assert np.all(moved[want]) and not np.any(moved[away])


def test_trace_outside_the_grid_counts_as_off_road():
    grid = EvalGrid.around(np.array([[0.0, 0.0], [10.0, 0.0]]), 1.0, 0.2)
    mask = np.ones(grid.shape, bool)
    assert trace_accuracy(mask, grid, np.array([[0.0, 0.0], [10.0, 0.0]])) == 1.0
    assert trace_accuracy(mask, grid, np.array([[0.0, 50.0], [10.0, 50.0]])) == 0.0


def test_bad_input_is_named():
    grid = EvalGrid.around(RIGHT_LANE_PATH, 5.0, 0.5)
    with pytest.raises(ValueError, match="path"):
        swath_mask(grid, np.zeros((1, 2)), 5.0)
    with pytest.raises(ValueError, match="half_width"):
        swath_mask(grid, RIGHT_LANE_PATH, 0.0)
    with pytest.raises(ValueError, match="one shape"):
        road_iou(np.zeros((2, 2), bool), np.zeros((3, 3), bool), np.zeros((2, 2), bool))
