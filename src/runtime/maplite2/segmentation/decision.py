"""Decision rule of the BEV segmenter: class probabilities -> labels, with per-class log-prior shifts (thesis 4.4.2).

The thesis scores the segmenter by per-class accuracy (the row-normalised confusion diagonal of
Fig. 4-5, i.e. per-class recall). The arg-max of the posterior maximises overall accuracy instead,
which favours the frequent classes: lane lines are ~1 % of the cells and intersections a few %.
Post-hoc logit adjustment (ours, beyond the thesis; Menon et al., "Long-tail learning via logit
adjustment", ICLR 2021) labels each cell ``argmax_c log p_c + b_c`` with one shift per class,
``b_0 = 0`` (background) fixed, fitted on validation frames to maximise the mean per-class recall
(balanced accuracy). The thesis's own operating point is of this kind: 15 % of its road cells are
labelled lane line (Fig. 4-5).

``fit_class_log_bias`` is a coordinate search on a fixed grid (deterministic; seconds on 5 x 10^5 cells):
balanced accuracy is piecewise constant in b, so a gradient method has nothing to follow.
Numpy only: the car runs ``decide``; training and the benchmark run the fit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

LOG_FLOOR = 1e-6          # ours: probabilities are clipped here before the log (exact zeros from softmax underflow)
BIAS_GRID = np.round(np.arange(-2.0, 6.0001, 0.25), 2)   # ours: log-prior shifts searched, in nats
MAX_CELLS = 500_000     # ours: cells used for the fit (a fixed random subset beyond this)


def decide(prob: np.ndarray, class_log_bias=None) -> np.ndarray:
    """(C, H, W) probabilities -> (H, W) uint8 labels: argmax of log p + bias (plain argmax for no / zero bias)."""
    prob = np.asarray(prob)
    if class_log_bias is None or not np.any(class_log_bias):
        return prob.argmax(axis=0).astype(np.uint8)
    bias = np.asarray(class_log_bias, np.float32).reshape(-1, *([1] * (prob.ndim - 1)))
    return (np.log(np.clip(prob, LOG_FLOOR, None)) + bias).argmax(axis=0).astype(np.uint8)


def recall_per_class(log_prob: np.ndarray, y: np.ndarray, bias: np.ndarray) -> np.ndarray:
    """(N, C) log-probabilities, (N,) true labels -> (C,) recall of argmax(log p + bias); NaN for absent classes."""
    c = log_prob.shape[1]
    pred = (log_prob + bias.astype(log_prob.dtype)).argmax(axis=1)
    counts = np.bincount(y * c + pred, minlength=c * c).reshape(c, c)
    rows = counts.sum(axis=1)
    return np.divide(np.diag(counts), rows, out=np.full(c, np.nan), where=rows > 0)


@dataclass
class BiasFit:
    class_log_bias: list[float]     # per class, class 0 fixed at 0
    balanced_accuracy: float        # mean recall over the classes present, with the bias
    balanced_accuracy_argmax: float  # the same with plain argmax
    recall: list[float]
    recall_argmax: list[float]
    cells: int


def fit_class_log_bias(prob: np.ndarray, y: np.ndarray, grid=BIAS_GRID, sweeps: int = 3,
                       max_cells: int = MAX_CELLS, seed: int = 0) -> BiasFit:
    """Fit per-class log-prior shifts maximising the mean per-class recall on labelled cells.

    ``prob`` (N, C) class probabilities of N cells, ``y`` (N,) their true classes (0..C-1; cells
    without a label or data must be removed by the caller). Coordinate search over ``grid`` for
    classes 1..C-1 along each class's axis and along all of them together (shifts within ``grid``,
    steps of its spacing), ``sweeps`` rounds, ties broken towards the smaller step, from 0."""
    prob = np.asarray(prob)
    y = np.asarray(y).astype(np.int64).reshape(-1)
    if prob.ndim != 2 or len(prob) != len(y):
        raise ValueError(f"fit_class_log_bias: probabilities {prob.shape} and labels {y.shape}; "
                         "expected (N, C) and (N,)")
    n_classes = prob.shape[1]
    if len(y) == 0 or y.min() < 0 or y.max() >= n_classes:
        raise ValueError(f"fit_class_log_bias: {len(y)} labels in [{y.min() if len(y) else '-'}, "
                         f"{y.max() if len(y) else '-'}]; expected at least one, each in 0..{n_classes - 1}")
    if len(y) > max_cells:
        keep = np.random.default_rng(seed).choice(len(y), max_cells, replace=False)
        prob, y = prob[keep], y[keep]
    log_prob = np.log(np.clip(prob.astype(np.float32), LOG_FLOOR, None))
    present = np.bincount(y, minlength=n_classes) > 0

    def score(b):
        return float(np.nanmean(recall_per_class(log_prob, y, b)[present]))

    # directions: each class alone, and every class against background together (the shifts are
    # correlated: lane lines and intersections are carved out of road)
    directions = [np.eye(n_classes)[c] for c in range(1, n_classes)] + [np.r_[0.0, np.ones(n_classes - 1)]]
    lo, hi = float(np.min(grid)), float(np.max(grid))
    steps = sorted({round(float(v) - float(w), 4) for v in grid for w in grid} - {0.0}, key=abs)
    bias = np.zeros(n_classes)
    best = base = score(bias)
    for _ in range(sweeps):
        moved = False
        for d in directions:
            for t in steps:   # ties -> the smallest step
                trial = bias + t * d
                if trial.min() < lo - 1e-9 or trial.max() > hi + 1e-9:
                    continue
                s = score(trial)
                if s > best + 1e-12:
                    best, bias, moved = s, trial, True
        if not moved:
            break
    return BiasFit([float(v) for v in bias], best, base,
                   [float(v) for v in recall_per_class(log_prob, y, bias)],
                   [float(v) for v in recall_per_class(log_prob, y, np.zeros(n_classes))], int(len(y)))
