"""Speed of the BEV segmenter per frame on CPU (thesis 4.3.2; medians, ratios:
ARCHITECTURE.md, Tests and experiments).

Measures, in one process on the same BEV frame at the default grid (256 x 256 cells at 0.2 m
from the BEV world when data/bev_synth_osm exists, else a random frame of the model's grid):
  onnx_1thread       ``BevSegmenter`` (normalise + ONNX inference + labels), 1 intra-op thread;
  onnx_default       the same with onnxruntime's default thread count;
  torch_1thread      the LightningModule's forward on the normalised frame, torch with 1 thread;
  torch_default      the same with torch's default threads;
and reports medians of wall clock and process CPU time (on a shared machine the CPU time is the
cost without the wait for a core) and torch / ONNX ratios. Uses the trained checkpoint
logs/train/runs/bev_deeplab/checkpoints/best.ckpt when present, else a freshly initialised
network of the default config (inference cost does not depend on the weights).

Usage: python experiments/bench_bev_segmenter.py [--repeats 11] [--ckpt PATH]
Writes experiments/results/bench_bev_segmenter.json.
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

import numpy as np
import torch

from src.learning.checkpoints import selected_checkpoint
from src.utils.paths import display_path
from src.utils.timing import median_time


def _module(ckpt: str | None):
    from omegaconf import OmegaConf

    from src.learning.bev_segmentation.module import BevSegmentationModule

    path = Path(ckpt) if ckpt else selected_checkpoint(ROOT / "logs" / "train" / "runs" / "bev_deeplab")
    if path.is_file():
        return BevSegmentationModule.load_from_checkpoint(str(path), map_location="cpu").eval(), display_path(path)
    cfg = OmegaConf.load(ROOT / "configs" / "model" / "bev_deeplab.yaml").model
    module = BevSegmentationModule(net=OmegaConf.to_container(cfg.net), example_shape=(256, 256))
    return module.eval(), "untrained (configs/model/bev_deeplab.yaml)"


def _frame(shape) -> tuple[np.ndarray, str]:
    from src.data.bev.frames import read_bev_dataset

    root = ROOT / "data" / "bev_synth_osm"
    if (root / "manifest.json").is_file():
        ds = read_bev_dataset(root, check_values=False)
        m = (ds.split("heldout") or list(ds.maps.values()))[0]
        return np.asarray(m.bev[len(m) // 2], np.float32), f"{root.name}/{m.name} frame {len(m) // 2}"
    rng = np.random.default_rng(0)
    bev = rng.random((6, *shape)).astype(np.float32)
    bev[:5, : shape[0] // 4] = np.nan
    return bev, "random"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=11)
    parser.add_argument("--ckpt", default=None)
    args = parser.parse_args()

    from src.learning.onnx_export import export_onnx
    from src.runtime.maplite2.segmentation.segmenter import BevSegmenter, normalise

    default_threads = torch.get_num_threads()
    module, source = _module(args.ckpt)
    bev, frame = _frame(tuple(module.grid_shape.tolist()))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bev.onnx"
        report = export_onnx(module, module.example_input_array, path, *module.onnx_io_names(),
                             metadata=module.onnx_metadata(), check_batch_sizes=(1,))
        results = {}
        for label, threads in (("1thread", 1), ("default", 0)):
            seg = BevSegmenter(path, threads=threads)
            assert seg(bev).ok
            results[f"onnx_{label}"] = median_time(lambda: seg(bev), args.repeats)
    x = torch.from_numpy(normalise(bev, module.norm_mean.numpy(), module.norm_std.numpy()))[None]
    for label, threads in (("1thread", 1), ("default", default_threads)):
        torch.set_num_threads(threads)

        def run():
            with torch.no_grad():
                module(x)

        results[f"torch_{label}"] = median_time(run, args.repeats)
    torch.set_num_threads(default_threads)

    out = {"frame": frame, "frame_shape": list(bev.shape), "model": source,
           "backbone": module.onnx_metadata()["backbone"], "onnx_vs_torch_max_abs_diff": report.max_abs_diff}
    for key, (wall, cpu) in results.items():
        out[f"{key}_ms"] = round(1e3 * wall, 2)
        out[f"{key}_cpu_ms"] = round(1e3 * cpu, 2)
    for label in ("1thread", "default"):
        out[f"torch_over_onnx_{label}"] = round(results[f"torch_{label}"][0] / results[f"onnx_{label}"][0], 2)
    out.update(repeats=args.repeats, torch_default_threads=default_threads, machine=platform.platform(),
               cpu_count=os.cpu_count(), load_average=list(os.getloadavg()))
    dest = ROOT / "experiments" / "results" / "bench_bev_segmenter.json"
    dest.write_text(json.dumps(out, indent=2) + "\n")
    print(json.dumps(out, indent=2))
    print(f"written {dest}")


if __name__ == "__main__":
    main()
