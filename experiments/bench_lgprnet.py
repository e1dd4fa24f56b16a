"""Speed of LGPRNet (thesis 5.6; ARCHITECTURE.md, "Tests and experiments"): medians and ratios in one run.

- ONNX on one CPU thread, batch 1: frames/s against the sensor's 126 Hz and against the same
  model in torch (1 thread, eval, no grad);
- the window datamodule: samples/s of one worker (batch assembly from the packed runs);
- CPU training throughput: samples/s of optimiser steps at the default size;
- the runtime localizer in tracking (``LGPRNetLocalizer.localize`` on a packed map, one coarse
  pose per target frame): target frames/s at 1-4 window phases (batch = phases), against
  126 Hz; the weather benchmark localizes every 2nd sweep (63 Hz).

python experiments/bench_lgprnet.py [--onnx model.onnx] [--repeats 5]
Writes experiments/results/bench_lgprnet.json. Without --onnx, the default-size network
(configs/model/lgprnet.yaml) is exported untrained to a temporary file (same graph, same speed).
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from omegaconf import OmegaConf

ROOT = Path(__file__).resolve().parents[1]
SENSOR_HZ = 126.0


def default_module():
    from src.learning.lgprnet.module import LGPRNetModule

    cfg = OmegaConf.load(ROOT / "configs/model/lgprnet.yaml").model
    kwargs = {k: v for k, v in OmegaConf.to_container(cfg).items() if k != "_target_"}
    return LGPRNetModule(**kwargs)


def rate(fn, n: int, repeats: int) -> float:
    """Median calls/s of ``fn`` over ``repeats`` blocks of ``n`` calls (after one warm-up block)."""
    for _ in range(max(1, n // 10)):
        fn()
    rates = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        rates.append(n / (time.perf_counter() - t0))
    return statistics.median(rates)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--onnx", type=Path, default=None)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--out", type=Path, default=ROOT / "experiments/results/bench_lgprnet.json")
    args = ap.parse_args()
    torch.set_num_threads(1)
    from src.learning.onnx_export import export_onnx
    from src.runtime.onnx_model import OnnxModel

    module = default_module().eval()
    onnx_path = args.onnx
    if onnx_path is None:
        onnx_path = Path(tempfile.mkdtemp()) / "lgprnet_default.onnx"
        export_onnx(module, module.example_input_array, onnx_path, *module.onnx_io_names(), metadata=module.onnx_metadata())
    ort_model = OnnxModel(onnx_path, threads=1)
    x = np.random.default_rng(0).standard_normal((1, *module.example_input_array.shape[1:])).astype(np.float32)
    xt = torch.from_numpy(x)
    ort_hz = rate(lambda: ort_model(x), 200, args.repeats)
    with torch.no_grad():
        torch_hz = rate(lambda: module(xt), 100, args.repeats)

    results = {"onnx_1thread_batch1_hz": ort_hz, "torch_1thread_batch1_hz": torch_hz,
               "onnx_vs_sensor_126hz": ort_hz / SENSOR_HZ, "onnx_vs_torch": ort_hz / torch_hz}

    packed = ROOT / "data/cache/grounded_packed/grounded_synth"
    if (packed / "run_0001" / "manifest.json").exists():
        from src.learning.lgprnet.datamodule import LGPRWindowDataModule

        dcfg = OmegaConf.load(ROOT / "configs/data/lgpr_windows.yaml")
        dm = LGPRWindowDataModule(root=str(ROOT / "data/grounded_synth"), packed_dir=str(packed.parent),
                                  routes=OmegaConf.to_container(dcfg.routes), geometry=module.geometry,
                                  batch_size=int(dcfg.batch_size), train_batches=10_000)
        sampler = dm.sampler("train")
        rng = np.random.default_rng(0)
        bs = int(dcfg.batch_size)
        results["datamodule_samples_per_s_per_worker"] = bs * rate(lambda: sampler.batch(rng, bs), 20, args.repeats)
        batch = {k: torch.from_numpy(v) for k, v in sampler.batch(rng, bs).items()}
        module.train()
        opt = torch.optim.AdamW(module.parameters(), lr=1e-3)

        def step():
            loss = module.losses(batch)["loss"]
            opt.zero_grad()
            loss.backward()
            opt.step()

        results["cpu_training_samples_per_s_1thread"] = bs * rate(step, 5, args.repeats)
        results["datamodule_vs_training"] = (results["datamodule_samples_per_s_per_worker"]
                                             / results["cpu_training_samples_per_s_1thread"])
    map_dir, target_dir = packed / "run_0011", packed / "run_0012"
    if (map_dir / "manifest.json").exists() and (target_dir / "manifest.json").exists():
        from src.data.grounded.packer import open_packed
        from src.runtime.lgpr.windows import WindowGeometry
        from src.runtime.lgpr.lgprnet_localizer import LGPRNetLocalizer

        run = open_packed(target_dir)
        frames, p = run.frames("gmr"), run.poses
        truth = np.stack([p["x"], p["y"], p["yaw"]], -1)
        rows = np.linspace(len(run) // 4, 3 * len(run) // 4, 64).astype(int)
        for phases in (1, 2, 3, 4):
            loc = LGPRNetLocalizer.from_packed(onnx_path, map_dir, geometry=WindowGeometry(**module.geometry),
                                               min_probability=0.0, phases=phases)
            it = iter(np.resize(rows, 100_000))

            def localize_one():
                i = next(it)
                loc.localize(frames[i], truth[i])

            hz = rate(localize_one, 50, args.repeats)
            results[f"localizer_tracking_hz_phases_{phases}"] = hz
            results[f"localizer_phases_{phases}_vs_sensor_126hz"] = hz / SENSOR_HZ
    results["machine"] = {"cpu": platform.processor() or platform.machine(), "torch": torch.__version__,
                          "note": "shared 2-core CPU; medians of blocks"}
    results["onnx"] = str(onnx_path)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=2))
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
