"""The segmenter's decision rule (src/runtime/maplite2/segmentation/decision.py): plain arg-max, and per-class
log-prior shifts fitted for balanced accuracy, against cases with a known answer."""

import numpy as np
import pytest

from src.runtime.maplite2.segmentation.decision import decide, fit_class_log_bias, recall_per_class


def _rare_class_cells(seed=0):
    """1000 class-0 cells with p2 in [0, 0.3] and 100 class-2 cells with p2 in [0.35, 0.5]: the arg-max
    never says 2; a shift b2 with log(0.65 / 0.35) < b2 < log(0.7 / 0.3), i.e. 0.62 < b2 < 0.85,
    separates them exactly (0.75 on the 0.25 grid). Class 1 never occurs and is never likely."""
    rng = np.random.default_rng(seed)
    p2 = np.r_[rng.uniform(0.0, 0.3, 1000), rng.uniform(0.35, 0.5, 100)]
    prob = np.stack([1.0 - p2 - 1e-4, np.full_like(p2, 1e-4), p2], axis=1)
    y = np.r_[np.zeros(1000, int), np.full(100, 2)]
    return prob, y


def test_the_fit_finds_the_separating_shift():
    prob, y = _rare_class_cells()
    fit = fit_class_log_bias(prob, y)
    assert fit.recall_argmax[2] == 0.0 and fit.balanced_accuracy_argmax == pytest.approx(0.5)
    assert fit.class_log_bias == [0.0, 0.0, 0.75]            # the absent class is left alone
    assert fit.balanced_accuracy == 1.0 and fit.recall[0] == 1.0 and fit.recall[2] == 1.0
    assert np.isnan(fit.recall[1]) and fit.cells == 1100


def test_decide_applies_the_shift_per_cell_and_zero_is_the_argmax():
    prob, y = _rare_class_cells()
    grid = prob.T.reshape(3, 11, 100)                         # (C, H, W)
    np.testing.assert_array_equal(decide(grid), grid.argmax(0))
    np.testing.assert_array_equal(decide(grid, [0.0, 0.0, 0.0]), grid.argmax(0))
    labels = decide(grid, [0.0, 0.0, 0.75])
    assert labels.dtype == np.uint8
    np.testing.assert_array_equal(labels.reshape(-1), y)


def test_recall_per_class_counts_rows():
    log_prob = np.log(np.array([[0.9, 0.1], [0.6, 0.4], [0.2, 0.8], [0.3, 0.7]]))
    y = np.array([0, 1, 1, 1])
    np.testing.assert_allclose(recall_per_class(log_prob, y, np.zeros(2)), [1.0, 2 / 3])
    np.testing.assert_allclose(recall_per_class(log_prob, y, np.array([0.0, 1.0])), [1.0, 1.0])
    np.testing.assert_allclose(recall_per_class(log_prob, y, np.array([0.0, 2.5])), [0.0, 1.0])


def test_a_calibrated_fit_never_scores_below_the_argmax_on_its_cells():
    rng = np.random.default_rng(3)
    logits = rng.normal(size=(5000, 4)) + np.array([2.0, 1.0, 0.0, -1.0])
    prob = np.exp(logits) / np.exp(logits).sum(1, keepdims=True)
    y = np.array([rng.choice(4, p=p) for p in prob])
    fit = fit_class_log_bias(prob, y)
    assert fit.class_log_bias[0] == 0.0 and fit.balanced_accuracy >= fit.balanced_accuracy_argmax
    assert fit.balanced_accuracy > fit.balanced_accuracy_argmax + 0.02      # the rare classes gain


@pytest.mark.parametrize("prob, y, match", [
    (np.ones((3, 2)) / 2, np.array([0, 1]), r"\(N, C\) and \(N,\)"),
    (np.ones((2, 2)) / 2, np.array([0, 2]), r"each in 0..1"),
    (np.ones((0, 2)), np.array([], int), r"expected at least one"),
])
def test_bad_input_names_what_was_expected(prob, y, match):
    with pytest.raises(ValueError, match=match):
        fit_class_log_bias(prob, y)
