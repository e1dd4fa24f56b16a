"""Road segmentation metrics of thesis Table 3.1: precision, recall, F1, accuracy over scored points.

Road is the positive class. Counts are summed over all scans of a set before the ratios (as the
thesis pools its 55M points), so large and small scans weigh by their points.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np


@dataclass
class Counts:
    tp: int = 0
    fp: int = 0
    fn: int = 0
    tn: int = 0

    def add(self, pred: np.ndarray, label: np.ndarray, mask: np.ndarray | None = None) -> Counts:
        pred, label = np.asarray(pred, bool), np.asarray(label)
        keep = label >= 0 if mask is None else (np.asarray(mask, bool) & (label >= 0))
        p, t = pred[keep], label[keep] == 1
        self.tp += int(np.sum(p & t))
        self.fp += int(np.sum(p & ~t))
        self.fn += int(np.sum(~p & t))
        self.tn += int(np.sum(~p & ~t))
        return self

    def metrics(self) -> dict[str, float]:
        n = self.tp + self.fp + self.fn + self.tn
        precision = self.tp / max(self.tp + self.fp, 1)
        recall = self.tp / max(self.tp + self.fn, 1)
        f1 = 2 * precision * recall / max(precision + recall, 1e-12)
        return {"precision": precision, "recall": recall, "f1": f1, "accuracy": (self.tp + self.tn) / max(n, 1),
                "points": n}

    def as_dict(self) -> dict:
        return asdict(self)
