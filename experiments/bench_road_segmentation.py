"""Speed of road segmentation per scan on one CPU core (thesis 3.3.2 / Table 3.1; medians,
ratios: ARCHITECTURE.md, Tests and experiments).

Measures, in one process and on the same ~130k-point scan (a full 64 x 2048 revolution of the
synthetic HDL-64 world, non-returns included):
  svm_runtime   the car's SVM path: ``RoadSegmenter`` = the five features + ONNX inference;
  svm_features  the features alone;
  pointnet      ``RoadSegmenter`` with the PointNet ONNX model (features + inference);
  sparseconv    features + voxelisation + the spconv U-Net in torch (no ONNX form);
and reports medians (wall clock, and process CPU time, which on a shared machine is the cost without
the wait for a core), each network as a ratio to the SVM path, and the SVM against the goal of 10x
the thesis's 0.19 s (19 ms). Uses the trained checkpoints under logs/train/runs/road_<model>/
when present, else freshly initialised networks of the configured size (inference cost does not
depend on the weights) and an SVM fitted on the scan itself.

Usage: python experiments/bench_road_segmentation.py [--repeats 15] [--scan PATH.pcd]
Writes experiments/results/bench_road_segmentation.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np
import torch

from src.learning.checkpoints import selected_checkpoint
from src.utils.paths import display_path
from src.utils.timing import median_time

THESIS_SVM_S = 0.19


def _scan(path: str | None):
    from src.data.lidar.pcd import read_scan_pcd

    if path:
        return read_scan_pcd(path)
    default = ROOT / "data" / "lidar_synth" / "scans" / "000050.pcd"
    if default.is_file():
        return read_scan_pcd(default, default.parents[1] / "labels" / default.with_suffix(".label").name)
    from src.data.lidar.scan import Scan, road_labels
    from src.sim.lidar.scan import render_scan
    from src.sim.lidar.scene import SceneParams, draw_scene
    from src.sim.lidar.sensor import SensorParams, draw_lasers

    rng = np.random.default_rng(0)
    sensor = SensorParams()
    s = render_scan(draw_scene(SceneParams(), rng, "rural"), sensor, draw_lasers(sensor, rng), rng)
    return Scan(s.xyz, s.intensity, s.ring, s.returned, road_labels(s.semantic), "rendered")


def _module(name: str):
    from src.learning.road_segmentation.module import RoadNetModule, RoadSVMModule

    ckpt = selected_checkpoint(ROOT / "logs" / "train" / "runs" / f"road_{name}")
    cls = RoadSVMModule if name == "svm" else RoadNetModule
    if ckpt.is_file():
        return cls.load_from_checkpoint(str(ckpt), map_location="cpu").eval(), display_path(ckpt)
    if name == "svm":
        return cls(), "fitted on the benchmark scan"
    import yaml

    net = yaml.safe_load((ROOT / "configs" / "model" / f"{name}.yaml").read_text())["model"]["net"]
    return cls(arch=name, net=net).eval(), "initialised (configs/model)"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--scan", default=None)
    args = parser.parse_args()
    torch.set_num_threads(1)

    from src.learning.road_segmentation.dataset import scan_to_item
    from src.learning.onnx_export import export_onnx
    from src.runtime.maplite.perception.road_features import road_features
    from src.runtime.maplite.perception.road_segmenter import RoadSegmenter

    scan = _scan(args.scan)
    models, sources = {}, {}
    for name in ("svm", "pointnet", "sparseconv"):
        models[name], sources[name] = _module(name)
    if not bool(models["svm"].fitted):
        f = road_features(scan.xyz, scan.intensity, scan.ring, scan.returned)
        models["svm"].fit_svm([{"features": torch.from_numpy(f), "label": torch.from_numpy(scan.label.astype(np.int64))}])

    results: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        segmenters = {}
        for name in ("svm", "pointnet"):
            m = models[name]
            path = Path(tmp) / f"{name}.onnx"
            export_onnx(m if name == "svm" else m.net, m.example_input_array, path, *m.onnx_io_names(),
                        metadata=m.onnx_metadata())
            segmenters[name] = RoadSegmenter(path, threads=1)
        args_scan = (scan.xyz, scan.intensity, scan.ring, scan.returned)
        timings = {"svm_runtime": median_time(lambda: segmenters["svm"](*args_scan), args.repeats),
                   "svm_features": median_time(lambda: road_features(*args_scan), args.repeats),
                   "pointnet": median_time(lambda: segmenters["pointnet"](*args_scan), max(3, args.repeats // 3))}
        sc = models["sparseconv"]

        def sparse():
            item = scan_to_item(scan, tuple(sc.hparams.window))
            with torch.no_grad():
                sc.logits(item)

        timings["sparseconv"] = median_time(sparse, max(3, args.repeats // 3))
    for key, (wall, cpu) in timings.items():
        results[f"{key}_s"], results[f"{key}_cpu_s"] = wall, cpu
    svm = results["svm_runtime_s"]
    report = {
        "scan_points": len(scan), "returned_points": int(scan.returned.sum()), "threads": 1,
        **{k: round(v, 5) for k, v in results.items()},
        "svm_vs_goal_19ms": round(svm / (THESIS_SVM_S / 10), 3),
        "svm_cpu_vs_goal_19ms": round(results["svm_runtime_cpu_s"] / (THESIS_SVM_S / 10), 3),
        "svm_speedup_vs_thesis": round(THESIS_SVM_S / svm, 1),
        "pointnet_over_svm": round(results["pointnet_s"] / svm, 1),
        "sparseconv_over_svm": round(results["sparseconv_s"] / svm, 1),
        "models": sources, "repeats": args.repeats, "machine": platform.platform(), "cpu_count": os.cpu_count(),
        "load_average": os.getloadavg(),
    }
    out = ROOT / "experiments" / "results" / "bench_road_segmentation.json"
    out.write_text(json.dumps(report, indent=2) + "\n")
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
