"""Thesis 4.4.2 / Fig. 4-5 for our BEV segmenter: `python evaluate.py benchmark=bev_segmentation`.

The trained DeepLabv3 (``checkpoint``: the evaluate task passes ``benchmark.checkpoint`` or
``${runs_dir}/bev_deeplab/checkpoints/best.ckpt``, the epoch with the lowest val loss, after
training it with ``train.py model=bev_deeplab`` when missing; src/tasks/requirements.py) is
exported to ONNX and run as the car runs it, through ``src.runtime.maplite2.segmentation.segmenter`` on the raw BEV
frames, on every frame of the held-out map. Cells without sensor data (label 255, or every sensor
channel NaN) are excluded, as in training. Writes to ``output_dir``:

- ``bev_segmentation.json``: {"heldout_map", "frames", "valid_cells", "overall_accuracy",
  "per_class" (row-normalised confusion diagonal = per-class recall, as Fig. 4-5), "iou", "miou",
  "confusion" (4x4, rows = true class, row-normalised), "counts" (4x4 cell counts),
  "runtime_ms_median", "thesis" (the 4.4.2 numbers for reference), "decision": "argmax" (the rule
  the pipeline runs) and, with ``benchmark.calibrate`` (default), "calibrated": the same scores
  under per-class log-prior shifts fitted on the val map for balanced accuracy
  (``src.runtime.maplite2.segmentation.decision``) with the shifts and the val fit, and "intersection_by_depth": the
  intersection cells binned by their distance to the nearest road / lane-line cell, with each rule's
  recall per bin and the share of its misses within 2 and 3 m of the junction mouth (a junction's
  extent along its arms is a convention of each map's annotation; a miss deep inside is not)};
- ``bev_segmentation_confusion.png``: the confusion matrix drawn like Fig. 4-5 (and
  ``_confusion_calibrated.png`` for the calibrated rule);
- ``bev_segmentation_frame.png``: one frame's channels (intensity, height, RGB, SDT), label,
  prediction and the per-class occlusion-aware signed distance transforms of the prediction
  (``src.runtime.maplite2.distance_transforms.class_distance_transforms``; like Figs. 4-4, 4-6).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

import cv2
import numpy as np
from rich.console import Console
from rich.table import Table as RichTable

from src.data.bev.frames import CHANNELS, CLASSES, IGNORE_INDEX, read_bev_dataset
from src.learning.bev_segmentation.module import BevSegmentationModule, scores
from src.learning.onnx_export import export_onnx
from src.runtime.maplite2.segmentation.decision import decide, fit_class_log_bias
from src.runtime.maplite2.segmentation.segmenter import BevSegmenter, no_data
from src.learning.torch_threads import torch_threads
from src.utils.atomic import atomic_write_text
from src.utils.config import from_mapping
from src.utils.paths import display_path

console = Console()
# thesis 4.4.2 (validation sequences) and Fig. 4-5, rows = true class
THESIS = {"overall_accuracy": 0.93,
          "per_class": {"background": 0.97, "road": 0.82, "intersection": 0.96, "lane_line": 0.90},
          "confusion": [[0.97, 0.02, 0.0044, 0.0078], [0.016, 0.82, 0.012, 0.15],
                        [0.0081, 0.014, 0.96, 0.015], [0.0048, 0.082, 0.015, 0.90]]}
LABELS = ["Background", "Road", "Intersection", "Lane Line"]
CLASS_COLOURS = np.array([[0.85, 0.85, 0.85], [0.25, 0.25, 0.25], [0.95, 0.55, 0.1], [1.0, 0.95, 0.2]])


@dataclass(frozen=True)
class BevBenchmarkParams:
    """The keys of configs/benchmark/bev_segmentation.yaml (its comments say what each means)."""

    name: str
    data_root: str
    runs_dir: str
    checkpoint: str | None
    train_overrides: tuple
    limit_frames: int | None
    threads: int
    figure_frame: int | None
    calibrate: bool
    delta_max_m: float
    output_dir: str


def segmenter_checkpoint(checkpoint: str | None) -> Path:
    """The BEV segmenter's checkpoint file, which must exist (the evaluate task trains it first)."""
    if not checkpoint:
        raise ValueError("benchmark.checkpoint: not set; `python evaluate.py benchmark=bev_segmentation` passes the "
                         "trained segmenter (train.py model=bev_deeplab, trained there when missing)")
    path = Path(checkpoint)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no BEV segmenter checkpoint; `python train.py model=bev_deeplab` writes one")
    return path


def _heldout(dataset):
    maps = dataset.split("heldout") or dataset.split("val")
    if not maps:
        raise ValueError(f"{dataset.root}/manifest.json: no map with split 'heldout' (or 'val') to evaluate on")
    return maps[0]


DEPTH_EDGES_M = (0.0, 1.0, 2.0, 3.0, 5.0, 8.0, 12.0, float("inf"))   # ours: rim bins, then the junction interior
ROAD, INTERSECTION, LANE_LINE = (CLASSES.index(c) for c in ("road", "intersection", "lane_line"))
ROAD_CLASSES = (ROAD, LANE_LINE)   # the cells a junction's mouth opens onto


def intersection_depth_m(labels: np.ndarray, resolution_m: float) -> np.ndarray:
    """(H, W) distance (m) of every cell to the nearest road or lane-line labelled cell: for
    intersection cells, how deep inside the junction they lie from its mouth (where its extent is
    a convention of the map's annotation); inf where the frame has no road cell."""
    road = np.isin(labels, ROAD_CLASSES)
    if not road.any():
        return np.full(labels.shape, np.inf)
    return cv2.distanceTransform((~road).astype(np.uint8), cv2.DIST_L2, 5).astype(np.float64) * resolution_m


@dataclass
class DepthRecall:
    """Intersection cells by depth bin (``DEPTH_EDGES_M``): how many, and how many each rule labels
    intersection and road. Tells junctions missed whole from junction rims labelled road."""

    resolution_m: float
    cells: np.ndarray = field(default_factory=lambda: np.zeros(len(DEPTH_EDGES_M) - 1, np.int64))
    hits: dict = field(default_factory=dict)       # rule -> (bins,) cells labelled intersection
    to_road: dict = field(default_factory=dict)    # rule -> (bins,) cells labelled road

    def add(self, labels: np.ndarray, keep: np.ndarray, preds: dict) -> None:
        sel = keep & (labels == INTERSECTION)
        if not sel.any():
            return
        nb = len(DEPTH_EDGES_M) - 1
        b = np.clip(np.digitize(intersection_depth_m(labels, self.resolution_m)[sel], DEPTH_EDGES_M) - 1, 0, nb - 1)
        self.cells += np.bincount(b, minlength=nb)
        for rule, pred in preds.items():
            p = pred[sel]
            self.hits[rule] = self.hits.get(rule, 0) + np.bincount(b, weights=p == INTERSECTION, minlength=nb)
            self.to_road[rule] = self.to_road.get(rule, 0) + np.bincount(b, weights=p == ROAD, minlength=nb)

    def report(self) -> dict:
        cells = np.maximum(self.cells, 1)
        out = {"edges_m": [e if np.isfinite(e) else None for e in DEPTH_EDGES_M], "cells": self.cells.tolist()}
        for rule, hits in self.hits.items():
            misses = self.cells - hits
            out[rule] = {"recall": np.round(hits / cells, 4).tolist(),
                         "to_road": np.round(self.to_road[rule] / cells, 4).tolist(),
                         "misses_within_2m": round(float(misses[:2].sum() / max(misses.sum(), 1)), 4),
                         "misses_within_3m": round(float(misses[:3].sum() / max(misses.sum(), 1)), 4)}
        return out


def evaluate_map(segmenter: BevSegmenter, bev_map, limit: int | None = None, biases: dict | None = None,
                 depth: DepthRecall | None = None):
    """Pooled confusion counts (rows = true) over a map's frames of the segmenter's own labels,
    per-frame runtimes, frames, frames skipped, and {name: counts} of the decision rules ``biases``
    ({name: class log-bias}) applied to the same probabilities; ``depth`` (if given) collects the
    intersection cells by depth for the arg-max ("argmax") and every rule in ``biases``."""
    n = len(bev_map) if limit is None else min(limit, len(bev_map))
    k = len(CLASSES)
    counts = np.zeros((k, k), np.int64)
    extra = {name: np.zeros((k, k), np.int64) for name in (biases or {})}
    times, skipped = [], 0
    for i in range(n):
        bev = np.asarray(bev_map.bev[i], np.float32)
        out = segmenter(bev)
        if not out.ok:
            skipped += 1
            continue
        y = np.asarray(bev_map.labels[i]).astype(np.int64)
        keep = (y != IGNORE_INDEX) & ~no_data(bev)
        counts += np.bincount(y[keep] * k + out.labels[keep], minlength=k * k).reshape(k, k)
        preds = {"argmax": out.labels}
        for name, bias in (biases or {}).items():
            preds[name] = decide(out.probabilities, bias)
            extra[name] += np.bincount(y[keep] * k + preds[name][keep], minlength=k * k).reshape(k, k)
        if depth is not None:
            depth.add(y, keep, preds)
        times.append(out.runtime_s)
    return counts, times, n, skipped, extra


def labelled_probabilities(segmenter: BevSegmenter, bev_map, limit: int | None = None):
    """(N, C) float32 probabilities and (N,) labels of every labelled cell with data over a map's frames."""
    n = len(bev_map) if limit is None else min(limit, len(bev_map))
    probs, labels = [], []
    for i in range(n):
        bev = np.asarray(bev_map.bev[i], np.float32)
        out = segmenter(bev)
        if not out.ok:
            continue
        y = np.asarray(bev_map.labels[i]).astype(np.int64)
        keep = (y != IGNORE_INDEX) & ~no_data(bev)
        probs.append(out.probabilities[:, keep].T)
        labels.append(y[keep])
    if not probs:
        raise ValueError(f"{bev_map.name}: no labelled cells with data in {n} frames; nothing to calibrate on")
    return np.concatenate(probs).astype(np.float32), np.concatenate(labels)


def _scored(counts: np.ndarray) -> dict:
    """Accuracy, per-class recall, IoU and the row-normalised confusion of pooled counts, rounded."""
    s = scores(counts)
    rows = counts.sum(1, keepdims=True)
    conf = np.divide(counts, rows, out=np.zeros(counts.shape), where=rows > 0)
    return {"overall_accuracy": round(s["accuracy"], 4),
            "per_class": {c: round(float(v), 4) for c, v in zip(CLASSES, np.nan_to_num(s["per_class"]))},
            "iou": {c: round(float(v), 4) for c, v in zip(CLASSES, np.nan_to_num(s["iou"]))},
            "miou": round(s["miou"], 4), "confusion": conf.round(4).tolist(), "counts": counts.tolist()}


def _distance_transforms(labels: np.ndarray, valid: np.ndarray, resolution: float, delta_max: float):
    try:
        from src.runtime.maplite2.distance_transforms import class_distance_transforms
    except ImportError:
        return None
    out = class_distance_transforms(labels, valid, n_classes=len(CLASSES), resolution=resolution, delta_max=delta_max)
    if isinstance(out, dict):
        out = [out.get(name, out.get(i)) for i, name in enumerate(CLASSES)]
    return [np.asarray(d, dtype=np.float32) if d is not None else None for d in out]


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def confusion_figure(path: Path, confusion: np.ndarray, title: str) -> None:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.2, 5.2), dpi=120)
    im = ax.imshow(confusion, cmap="viridis", vmin=0, vmax=1)
    for r in range(len(CLASSES)):
        for c in range(len(CLASSES)):
            v = confusion[r, c]
            ax.text(c, r, f"{v:.2g}" if v < 0.995 else f"{v:.2f}", ha="center", va="center",
                    color="black" if v > 0.6 else "white", fontsize=10)
    ax.set_xticks(range(len(CLASSES)), LABELS, rotation=20)
    ax.set_yticks(range(len(CLASSES)), LABELS)
    ax.set_xlabel("predicted"), ax.set_ylabel("true"), ax.set_title(title, fontsize=10)
    fig.colorbar(im, ax=ax, fraction=0.046)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _colour(labels: np.ndarray) -> np.ndarray:
    img = np.ones((*labels.shape, 3))
    known = labels < len(CLASSES)
    img[known] = CLASS_COLOURS[labels[known]]
    return img  # white = no data


def frame_figure(path: Path, bev: np.ndarray, label: np.ndarray, pred: np.ndarray, dts, res: float,
                 title: str) -> None:
    plt = _plt()
    h, w = label.shape
    extent = [w / 2 * res, -w / 2 * res, -h / 2 * res, h / 2 * res]  # y left (+) to the left, x forward up
    fig, axes = plt.subplots(2, 5, figsize=(19, 8), dpi=100)
    rgb = np.nan_to_num(np.clip(np.moveaxis(bev[2:5], 0, -1), 0, 1), nan=1.0)
    panels = [("lidar intensity", bev[0], "gray"), ("height Z [m]", bev[1], "terrain"), ("RGB", rgb, None),
              ("SD-map distance transform [m]", bev[5], "magma"), ("label", _colour(label), None),
              ("prediction", _colour(pred), None)]
    for i, name in enumerate(CLASSES[1:], start=1):
        d = dts[i] if dts is not None else None
        panels.append((f"SDT {name} [m] (occlusion-aware)", d, "RdBu_r"))
    for ax, (name, img, cmap) in zip(axes.flat, panels):
        if img is None:
            ax.text(0.5, 0.5, "distance transform\nnot available", ha="center", va="center", transform=ax.transAxes)
        elif img.ndim == 3:
            ax.imshow(img, extent=extent, interpolation="nearest")
        else:
            lim = np.nanmax(np.abs(img)) if cmap == "RdBu_r" and np.isfinite(img).any() else None
            im = ax.imshow(img, cmap=cmap, extent=extent, interpolation="nearest",
                           vmin=-lim if lim else None, vmax=lim)
            fig.colorbar(im, ax=ax, fraction=0.046)
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("y left [m]", fontsize=8), ax.set_ylabel("x forward [m]", fontsize=8)
    legend = axes.flat[len(panels)]
    legend.axis("off")
    for k, (name, colour) in enumerate(zip(LABELS + ["no data"], [*CLASS_COLOURS, (1, 1, 1)])):
        legend.add_patch(plt.Rectangle((0.1, 0.8 - 0.15 * k), 0.12, 0.1, color=colour, ec="k",
                                       transform=legend.transAxes))
        legend.text(0.28, 0.85 - 0.15 * k, name, va="center", transform=legend.transAxes)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def run_benchmark(**benchmark) -> dict:
    """`python evaluate.py benchmark=bev_segmentation`: the keys of its config, see BevBenchmarkParams."""
    b = from_mapping(BevBenchmarkParams, benchmark, "configs/benchmark/bev_segmentation.yaml")
    with torch_threads(b.threads):
        return _run(b)


def _run(b: BevBenchmarkParams) -> dict:
    out_dir = Path(b.output_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    ckpt = segmenter_checkpoint(b.checkpoint)
    dataset = read_bev_dataset(b.data_root)
    held = _heldout(dataset)
    module = BevSegmentationModule.load_from_checkpoint(str(ckpt), map_location="cpu").eval()
    if module.grid_shape.tolist() != list(dataset.shape):
        console.print(f"[yellow]model grid {module.grid_shape.tolist()} != dataset {list(dataset.shape)}: "
                      "the runtime windows the frames[/yellow]")
    onnx_path = Path(b.runs_dir) / "bev_benchmark" / "bev_deeplab.onnx"
    report = export_onnx(module, module.example_input_array, onnx_path, *module.onnx_io_names(),
                         metadata=module.onnx_metadata(), check_batch_sizes=(1,))
    segmenter = BevSegmenter(onnx_path, resolution_m=dataset.resolution_m, threads=int(b.threads))

    calibration = None
    if b.calibrate:
        val = dataset.split("val")
        if not val:
            raise ValueError(f"{dataset.root}/manifest.json: no map with split 'val' to calibrate the decision rule "
                             "on; run with benchmark.calibrate=false")
        fit = fit_class_log_bias(*labelled_probabilities(segmenter, val[0], b.limit_frames))
        calibration = {"fitted_on": val[0].name, **asdict(fit)}
    biases = {"calibrated": calibration["class_log_bias"]} if calibration else {}
    depth = DepthRecall(dataset.resolution_m)
    counts, times, n, skipped, extra = evaluate_map(segmenter, held, b.limit_frames, biases, depth)
    if counts.sum() == 0:
        raise ValueError(f"{held.name}: no labelled cells with data in {n} frames; nothing to score")
    main = _scored(counts)
    conf = np.asarray(main["confusion"])
    result = {"heldout_map": held.name, "frames": n - skipped, "frames_skipped": skipped,
              "valid_cells": int(counts.sum()), "decision": "argmax", **main,
              "runtime_ms_median": round(1e3 * float(np.median(times)), 2) if times else None,
              "threads": int(b.threads), "onnx_vs_torch_max_abs_diff": report.max_abs_diff,
              "checkpoint": display_path(ckpt), "backbone": module.onnx_metadata()["backbone"], "thesis": THESIS}
    if calibration:
        result["calibrated"] = {**calibration, **_scored(extra["calibrated"])}
    result["intersection_by_depth"] = depth.report()
    atomic_write_text(out_dir / "bev_segmentation.json", json.dumps(result, indent=2) + "\n")

    confusion_figure(out_dir / "bev_segmentation_confusion.png", conf,
                     f"BEV segmentation, held-out map {held.name}\n({n - skipped} frames): "
                     f"overall accuracy {main['overall_accuracy']:.3f}")
    if calibration:
        cal = result["calibrated"]
        confusion_figure(out_dir / "bev_segmentation_confusion_calibrated.png", np.asarray(cal["confusion"]),
                         f"held-out {held.name}, overall accuracy {cal['overall_accuracy']:.3f}\n"
                         f"log-prior shifts {cal['class_log_bias']} fitted on {cal['fitted_on']}")
    k = b.figure_frame
    k = len(held) // 2 if k is None else min(int(k), len(held) - 1)
    bev = np.asarray(held.bev[k], np.float32)
    out = segmenter(bev)
    label = np.asarray(held.labels[k]).copy()
    label[no_data(bev)] = IGNORE_INDEX
    dts = _distance_transforms(out.labels, out.valid, dataset.resolution_m, float(b.delta_max_m)) if out.ok else None
    frame_figure(out_dir / "bev_segmentation_frame.png", bev, label, out.labels, dts, dataset.resolution_m,
                 f"held-out map {held.name}, frame {k}: channels {{{', '.join(CHANNELS)}}}, label, prediction, "
                 "distance transforms of the prediction")

    table = RichTable(title=f"BEV segmentation on held-out map {held.name} (thesis 4.4.2 in brackets)")
    cal = result.get("calibrated")
    for col in ("class", "accuracy (recall)", "IoU") + (("calibrated accuracy", "calibrated IoU") if cal else ()):
        table.add_column(col)
    for c in CLASSES:
        table.add_row(c, f"{result['per_class'][c]:.3f} ({THESIS['per_class'][c]:.2f})", f"{result['iou'][c]:.3f}",
                      *((f"{cal['per_class'][c]:.3f}", f"{cal['iou'][c]:.3f}") if cal else ()))
    table.add_row("overall", f"{result['overall_accuracy']:.3f} ({THESIS['overall_accuracy']:.2f})",
                  f"mIoU {result['miou']:.3f}",
                  *((f"{cal['overall_accuracy']:.3f}", f"mIoU {cal['miou']:.3f}") if cal else ()))
    console.print(table)
    by_depth = result["intersection_by_depth"]
    if by_depth["cells"] and sum(by_depth["cells"]):
        a = by_depth["argmax"]
        console.print(f"intersection recall by depth inside the junction (m, bins {by_depth['edges_m'][1:-1]}): "
                      f"{a['recall']}; arg-max misses within 2 m of its mouth: {a['misses_within_2m']:.2f}")
    console.print(f"written {out_dir / 'bev_segmentation.json'}, _confusion.png, _frame.png")
    return result
