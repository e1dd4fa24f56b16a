"""Thesis Table 3.1 for our three road classifiers: `python evaluate.py benchmark=road_segmentation` (3.4.2).

For each model (SVM, SparseConvNet, PointNet) trained on the synthetic lidar world only:
1. synthetic test split: precision, recall, F1, accuracy pooled over the returned, labelled
   points, and the median runtime per scan on ``threads`` cores. The SVM and PointNet run as the
   car runs them: exported to ONNX and called through ``src.runtime.maplite.perception.road_segmenter`` on the raw
   scan (features included). SparseConvNet has no ONNX form (see ``sparseconv_unet``) and runs
   in torch (features + voxelisation + network).
2. SemanticKITTI scan ``test_scan`` zero-shot;
3. the same after fine-tuning on ``finetune_scan`` (SVM: refitted on it; networks: ``steps``
   optimiser steps from the synthetic weights).
Writes ``road_segmentation.json`` ({split: {model: {precision, recall, f1, accuracy, runtime_s}}}),
``road_segmentation.md`` (the table, with the thesis's numbers for reference) and
``road_segmentation_bev.png`` (bird's-eye view of the real test scan, prediction vs truth).
The lidar world at ``data_root`` and each model's checkpoint (``checkpoints``) are read as they
are; ``python evaluate.py benchmark=road_segmentation`` writes the world and trains a model
(``train.py model=<name>``) first when missing (src/tasks/requirements.py).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from rich.console import Console
from rich.table import Table as RichTable

from src.learning.road_segmentation.dataset import SemanticKittiDataset, SyntheticLidarDataset
from src.evaluation.metrics.road_segmentation import Counts
from src.learning.onnx_export import export_onnx
from src.learning.road_segmentation.module import RoadNetModule, RoadSVMModule
from src.runtime.maplite.perception.road_segmenter import RoadSegmenter
from src.learning.torch_threads import torch_threads
from src.utils.atomic import atomic_write_text
from src.utils.config import from_mapping

console = Console()
THESIS = {"sparseconv": (0.92, 0.84, 0.88, 0.97, 0.27), "svm": (0.91, 0.84, 0.87, 0.96, 0.19),
          "pointnet": (0.45, 0.79, 0.57, 0.83, 2.32)}
LABELS = {"svm": "Linear SVM", "sparseconv": "SparseConvNet", "pointnet": "PointNet"}
SPLITS = ("synthetic", "semantickitti_zero_shot", "semantickitti_finetuned")


@dataclass(frozen=True)
class Finetune:
    """``finetune`` of configs/benchmark/road_segmentation.yaml: per network model, optimiser steps,
    learning rate and points per step on the fine-tuning scan."""

    steps: dict
    lr: dict
    max_points: dict


@dataclass(frozen=True)
class RoadBenchmarkParams:
    """The keys of configs/benchmark/road_segmentation.yaml (its comments say what each means)."""

    name: str
    models: tuple
    data_root: str
    runs_dir: str
    checkpoints: dict
    semantickitti_dir: str
    finetune_scan: str
    test_scan: str
    finetune: Finetune
    limit_test_scans: int | None
    threads: int
    figure_model: str | None
    output_dir: str


def _checkpoint(b: RoadBenchmarkParams, name: str) -> Path:
    """Model ``name``'s checkpoint file, which must exist (the evaluate task trains it first)."""
    given = b.checkpoints.get(name)
    if not given:
        raise ValueError(f"benchmark.checkpoints.{name}: not set; `python evaluate.py benchmark=road_segmentation` "
                         f"passes the trained model (train.py model={name}, trained there when missing)")
    path = Path(given)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no {name} checkpoint; `python train.py model={name}` writes one")
    return path


def _load(name: str, ckpt: Path):
    cls = RoadSVMModule if name == "svm" else RoadNetModule
    return cls.load_from_checkpoint(str(ckpt), map_location="cpu").eval()


class _Predictor:
    """Scan -> road scores: the ONNX runtime path (svm, pointnet) or torch (sparseconv)."""

    def __init__(self, name: str, module, work_dir: Path, threads: int):
        self.name, self.module = name, module
        if name == "sparseconv":
            self.segmenter = None
        else:
            path = work_dir / f"road_{name}.onnx"
            net = module if name == "svm" else module.net
            export_onnx(net, module.example_input_array, path, *module.onnx_io_names(), metadata=module.onnx_metadata())
            self.segmenter = RoadSegmenter(path, threads=threads)

    def __call__(self, scan) -> tuple[np.ndarray, float]:
        if self.segmenter is not None:
            out = self.segmenter(scan.xyz, scan.intensity, scan.ring, scan.returned)
            if not out.ok:
                raise RuntimeError(f"{scan.source}: {out.reason}")
            return out.road, out.runtime_s
        from src.learning.road_segmentation.dataset import scan_to_item

        start = time.perf_counter()
        item = scan_to_item(scan, tuple(self.module.hparams.window))
        with torch.no_grad():
            logits = self.module.logits(item)
        return (logits > 0).numpy(), time.perf_counter() - start


def _evaluate(predictor: _Predictor, scans) -> dict:
    counts, times = Counts(), []
    for scan in scans:
        road, seconds = predictor(scan)
        counts.add(road, scan.label, scan.returned)
        times.append(seconds)
    return {**counts.metrics(), "runtime_s": float(np.median(times)), "scans": len(times)}


def _finetune(b: RoadBenchmarkParams, name: str, ckpt: Path):
    module = _load(name, ckpt)
    if name == "svm":
        ds = SemanticKittiDataset(b.semantickitti_dir, [b.finetune_scan])
        module.fit_svm([ds[0]])
        return module.eval()
    import lightning as L

    from src.learning.road_segmentation.datamodule import LidarDataModule

    module.hparams.lr = float(b.finetune.lr[name])
    module.hparams.epochs = None
    dm = LidarDataModule(source="semantickitti", semantickitti_dir=str(b.semantickitti_dir),
                         train_scans=[b.finetune_scan], val_scans=[b.finetune_scan], test_scans=[b.test_scan],
                         max_points=int(b.finetune.max_points[name]))
    trainer = L.Trainer(max_steps=int(b.finetune.steps[name]), max_epochs=-1, limit_val_batches=0, logger=False,
                        enable_checkpointing=False, enable_progress_bar=False, enable_model_summary=False,
                        accelerator="cpu", deterministic=True)
    trainer.fit(module, datamodule=dm)
    return module.eval()


def _bev(path: Path, scan, road: np.ndarray, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    m = scan.returned & (scan.label >= 0)
    truth, pred = scan.label == 1, road
    groups = [("true road", m & truth & pred, "#303030"), ("missed road (FN)", m & truth & ~pred, "#1f77ff"),
              ("false road (FP)", m & ~truth & pred, "#e41a1c"), ("not road", m & ~truth & ~pred, "#a6d96a")]
    fig, ax = plt.subplots(figsize=(8, 8), dpi=120)
    for label, sel, colour in groups:
        ax.scatter(scan.xyz[sel, 0], scan.xyz[sel, 1], s=0.3, c=colour, label=f"{label} ({int(sel.sum())})", linewidths=0)
    ax.set_xlim(-40, 40), ax.set_ylim(-40, 40), ax.set_aspect("equal")
    ax.set_xlabel("x forward [m]"), ax.set_ylabel("y left [m]"), ax.set_title(title)
    ax.legend(loc="upper right", markerscale=20, fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _markdown(results: dict) -> str:
    lines = ["# Road surface segmentation (thesis Table 3.1)", "",
             ("Precision, recall, F1 (road = positive) and accuracy pooled over returned, labelled points; runtime = "
              "median seconds per scan on one CPU core (SVM and PointNet: features + ONNX runtime; SparseConvNet: torch)."),
             ""]
    for split in SPLITS:
        lines += [f"## {split}", "", "| model | precision | recall | F1 | accuracy | runtime (s) |", "|---|---|---|---|---|---|"]
        for name, m in results[split].items():
            lines.append(f"| {LABELS[name]} | {m['precision']:.3f} | {m['recall']:.3f} | {m['f1']:.3f} | "
                         f"{m['accuracy']:.3f} | {m['runtime_s']:.4f} |")
        lines.append("")
    lines += ["## thesis Table 3.1 (real rural Massachusetts scans, for reference)", "",
              "| model | precision | recall | F1 | accuracy | runtime (s) |", "|---|---|---|---|---|---|"]
    lines += [f"| {LABELS[k]} | " + " | ".join(f"{v:g}" for v in vals) + " |" for k, vals in THESIS.items()]
    return "\n".join(lines) + "\n"


def run_benchmark(**benchmark) -> dict:
    """`python evaluate.py benchmark=road_segmentation`: the keys of its config, see RoadBenchmarkParams."""
    b = from_mapping(RoadBenchmarkParams, benchmark, "configs/benchmark/road_segmentation.yaml")
    with torch_threads(b.threads):
        return _run(b)


def _run(b: RoadBenchmarkParams) -> dict:
    out_dir = Path(b.output_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    work = Path(b.runs_dir) / "road_benchmark"
    (work / "finetuned").mkdir(parents=True, exist_ok=True)
    synth = SyntheticLidarDataset(b.data_root, "test", limit=b.limit_test_scans)
    synth_scans = [synth._load(i) for i in range(len(synth))]
    real = SemanticKittiDataset(b.semantickitti_dir, [b.test_scan])._load(0)

    results = {split: {} for split in SPLITS}
    finetuned_road = {}
    for name in b.models:
        ckpt = _checkpoint(b, name)
        predictor = _Predictor(name, _load(name, ckpt), work, int(b.threads))
        results["synthetic"][name] = _evaluate(predictor, synth_scans)
        results["semantickitti_zero_shot"][name] = _evaluate(predictor, [real])
        tuned = _Predictor(name, _finetune(b, name, ckpt), work / "finetuned", int(b.threads))
        results["semantickitti_finetuned"][name] = _evaluate(tuned, [real])
        finetuned_road[name] = tuned(real)[0]
        console.print(f"{name}: " + ", ".join(f"{s} F1 {results[s][name]['f1']:.3f}" for s in SPLITS))

    best = b.figure_model or max(results["semantickitti_finetuned"], key=lambda k: results["semantickitti_finetuned"][k]["f1"])
    _bev(out_dir / "road_segmentation_bev.png", real, finetuned_road[best],
         f"SemanticKITTI {b.test_scan}: {LABELS[best]} fine-tuned on {b.finetune_scan} "
         f"(F1 {results['semantickitti_finetuned'][best]['f1']:.3f})")
    keys = ("precision", "recall", "f1", "accuracy", "runtime_s")
    compact = {s: {n: {k: round(float(m[k]), 4 if k != "runtime_s" else 5) for k in keys} for n, m in r.items()}
               for s, r in results.items()}
    atomic_write_text(out_dir / "road_segmentation.json", json.dumps(compact, indent=2) + "\n")
    atomic_write_text(out_dir / "road_segmentation.md", _markdown(results))
    for split in SPLITS:
        table = RichTable(title=f"road segmentation: {split}")
        for col in ("model", *keys):
            table.add_column(col)
        for name, m in results[split].items():
            table.add_row(LABELS[name], *(f"{m[k]:.4f}" for k in keys))
        console.print(table)
    console.print(f"written {out_dir / 'road_segmentation.json'}, .md, _bev.png")
    return compact
