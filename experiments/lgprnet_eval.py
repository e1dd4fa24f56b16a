"""LGPRNet on held-out routes: window errors vs "predict the window centre", AUC, causal runs.

Two evaluations of a trained checkpoint (thesis 5.7.4 protocol on the synthetic default):
1. windows (val and test routes, sampled as in training, target uniform in the window):
   mean / lateral / longitudinal error (m), yaw RMSE (rad) and the Eq. 6.1 score per target
   weather, the same for the window-centre baseline, and the AUC of the in-window probability;
2. causal runs (``src.runtime.lgpr.lgprnet_localizer.localize_run`` on the exported ONNX): each test
   target run against the clear map of its route, prior = previous estimate (GPS at the start and
   after a no-fix, searched over +-``--acquire-m`` along the track; the benchmark's tracking gate
   and window phases).

python experiments/lgprnet_eval.py --ckpt logs/train/runs/.../checkpoints/best.ckpt [--onnx model.onnx]
Writes experiments/results/lgprnet_eval.json.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch
from omegaconf import OmegaConf

ROOT = Path(__file__).resolve().parents[1]


def window_eval(module, dm, split: str) -> dict:
    from src.data.grounded.layout import WEATHERS
    from src.learning.lgprnet.module import auc, error_summary

    errs, bases, weathers, probs, insides = [], [], [], [], []
    with torch.no_grad():
        for batch in dm._loader(split):
            pose, prob = module(batch["x"])
            m = batch["inside"] > 0.5
            errs.append(((pose - batch["y"]) * batch["scale"])[m].numpy())
            bases.append(((0.5 - batch["y"]) * batch["scale"])[m].numpy())
            weathers.append(batch["weather"][m].numpy())
            probs.append(prob.numpy())
            insides.append(batch["inside"].numpy())
    err, base, w = np.concatenate(errs), np.concatenate(bases), np.concatenate(weathers)
    out = {"n_windows": int(sum(len(p) for p in probs)), "in_window_auc": auc(np.concatenate(probs), np.concatenate(insides))}
    for i, name in enumerate(WEATHERS):
        sel = w == i
        out[name] = {"lgprnet": error_summary(err[sel]), "window_centre": error_summary(base[sel]), "n": int(sel.sum())}
    out["all"] = {"lgprnet": error_summary(err), "window_centre": error_summary(base)}
    out["all"]["ratio_mean_error"] = out["all"]["window_centre"]["mean"] / out["all"]["lgprnet"]["mean"]
    return out


def benchmark_lgprnet_config(overrides: dict):
    """The weather benchmark's LGPRNet localizer and tracker (configs/benchmark/weather.yaml
    ``lgprnet_*``), with ``overrides`` (None values: the benchmark's)."""
    from src.runtime.lgpr.lgprnet_localizer import split_config

    path = ROOT / "configs/benchmark/weather.yaml"
    raw = OmegaConf.to_container(OmegaConf.load(path))
    keys = {k[len("lgprnet_"):]: v for k, v in raw.items()
            if k.startswith("lgprnet_") and k not in ("lgprnet_onnx", "lgprnet_geometry")}
    keys.update({k: v for k, v in overrides.items() if v is not None})
    return split_config(keys, str(path))


def causal_eval(onnx_path: Path, dm, geom, loc_cfg, run_cfg) -> dict:
    from src.data.grounded.reader import parse_runs_csv
    from src.learning.lgprnet.windows import select_pairs
    from src.runtime.lgpr.lgprnet_localizer import LGPRNetLocalizer, localize_run

    runs = parse_runs_csv(dm.root / "runs.csv")
    out: dict = {}
    cache = {}
    for m, t in select_pairs(runs, dm.split, "test"):
        if m.run_id not in cache:
            cache[m.run_id] = LGPRNetLocalizer.from_packed(onnx_path, dm.packed_root / m.dirname, geometry=geom,
                                                         config=loc_cfg)
        res = localize_run(cache[m.run_id], dm.packed_root / t.dirname, run_cfg)
        ok = res["ok"]
        e = res["estimate"][ok] - res["truth"][ok]
        yaw = res["truth"][ok, 2]
        lon = np.cos(yaw) * e[:, 0] + np.sin(yaw) * e[:, 1]
        lat = -np.sin(yaw) * e[:, 0] + np.cos(yaw) * e[:, 1]
        g = res["prior"][0] - res["truth"][0]
        rec = out.setdefault(t.weather, {"runs": [], "fix_rate": [], "mean": [], "lateral": [], "longitudinal": []})
        rec["runs"].append(t.run_id)
        rec["fix_rate"].append(float(ok.mean()))
        rec["mean"].append(float(np.hypot(lon, lat).mean()) if ok.any() else float("nan"))
        rec["lateral"].append(float(np.abs(lat).mean()) if ok.any() else float("nan"))
        rec["longitudinal"].append(float(np.abs(lon).mean()) if ok.any() else float("nan"))
        rec.setdefault("initial_gps_error_m", []).append(float(np.hypot(g[0], g[1])))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ckpt", type=Path, required=True)
    ap.add_argument("--onnx", type=Path, default=None)
    ap.add_argument("--test-batches", type=int, default=32)
    ap.add_argument("--every", type=int, default=4, help="localize every k-th frame of the causal runs")
    ap.add_argument("--acquire-m", type=float, default=None,
                    help="search +-this along the track from a GPS prior (default: configs/benchmark/weather.yaml lgprnet_acquire_m)")
    ap.add_argument("--gate-m", type=float, nargs=2, default=None,
                    help="tracking gate (along, lateral) (default: configs/benchmark/weather.yaml lgprnet_gate_m)")
    ap.add_argument("--phases", type=int, default=None,
                    help="window phases per coarse window (default: configs/benchmark/weather.yaml lgprnet_phases)")
    ap.add_argument("--out", type=Path, default=ROOT / "experiments/results/lgprnet_eval.json")
    args = ap.parse_args()
    torch.set_num_threads(1)
    from src.learning.lgprnet.datamodule import LGPRWindowDataModule
    from src.learning.lgprnet.module import LGPRNetModule
    from src.runtime.lgpr.windows import WindowGeometry
    from src.utils.paths import display_path

    module = LGPRNetModule.load_from_checkpoint(str(args.ckpt), map_location="cpu").eval()
    dcfg = OmegaConf.load(ROOT / "configs/data/lgpr_windows.yaml")
    dm = LGPRWindowDataModule(root=str(ROOT / "data/grounded_synth"), packed_dir=str(ROOT / "data/cache/grounded_packed"),
                              routes=OmegaConf.to_container(dcfg.routes), geometry=module.geometry,
                              batch_size=64, val_batches=args.test_batches, test_batches=args.test_batches, seed=1234)
    results = {"ckpt": display_path(args.ckpt), "val": window_eval(module, dm, "val"), "test": window_eval(module, dm, "test")}
    if args.onnx is not None:
        loc_cfg, run_cfg = benchmark_lgprnet_config({"every": args.every, "acquire_m": args.acquire_m,
                                                     "gate_m": args.gate_m, "phases": args.phases})
        results["causal_test"] = causal_eval(args.onnx, dm, WindowGeometry(**module.geometry), loc_cfg, run_cfg)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=2))
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
