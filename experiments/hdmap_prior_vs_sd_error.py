"""How the MapLite Prior's road IoU depends on the SD map's error (thesis 4.3.3, Table 4.2).

The prior is placed relative to the SD map, so its IoU against the true road is bounded by how far
the SD centrelines are from the truth. This replays the hdmap benchmark's Raw OSM and MapLite Prior
rows on the same 10 val / held-out sequences with each map's SD prior re-derived at several
``perturb_m`` (the peak of the smooth displacement field, src.data.maps.hd_to_sd; the BEV world
uses 8 m), same seed. No segmenter or estimator: those rows need frames rendered with the SD
channel of that SD map.

`python experiments/hdmap_prior_vs_sd_error.py [--perturb 0 2 4 6 8]`
-> experiments/results/hdmap_prior_vs_sd_error.{json,png}
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from omegaconf import OmegaConf  # noqa: E402

from src.data.bev.sequences import read_sequences  # noqa: E402
from src.data.maps.hd_to_sd import derive_sd_map  # noqa: E402
from src.data.maps.hd_raster import LabelRasterizer  # noqa: E402
from src.tasks.hdmap_benchmark import _prior, evaluate_sequence  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--perturb", type=float, nargs="+", default=[0.0, 2.0, 4.0, 6.0, 8.0])
    ap.add_argument("--data-root", default=str(ROOT / "data" / "bev_synth_osm"))
    ap.add_argument("--prior", default=str(ROOT / "data" / "maplite_prior.json"))
    ap.add_argument("--out", default=str(ROOT / "experiments" / "results" / "hdmap_prior_vs_sd_error"))
    args = ap.parse_args()
    bench = OmegaConf.load(ROOT / "configs" / "benchmark" / "hdmap.yaml")
    b = OmegaConf.create({"prior": args.prior, "corner_round": None,
                          **{k: bench[k] for k in ("raw_osm_lane_width_m", "swath_half_width_m", "eval_resolution_m", "delta_max_m")}})
    dataset, contexts, seqs = read_sequences(args.data_root, ("val", "heldout"))
    prior = _prior(b)
    labellers = {n: LabelRasterizer(c.hd) for n, c in contexts.items()}
    rows = ("raw_osm", "prior")
    out = {"perturb_m": [], "maps": sorted(contexts), "sequences": len(seqs), "rows": {}}
    for p in args.perturb:
        per = {r: {n: [] for n in contexts} for r in rows}
        for seq in seqs:
            ctx = contexts[seq.map_name]
            ctx_p = dataclasses.replace(ctx, sd=derive_sd_map(ctx.hd, perturb_m=p, seed=ctx.seed))
            res, _ = evaluate_sequence(seq, ctx_p, prior, rows, b, dataset.resolution_m, labellers[seq.map_name])
            for r in rows:
                per[r][seq.map_name].append(res["metrics"][r]["iou"])
        out["perturb_m"].append(p)
        for r in rows:
            ious = [v for n in contexts for v in per[r][n]]
            entry = out["rows"].setdefault(r, {"iou_mean": [], "iou_std": [], "per_map": {n: [] for n in contexts}})
            entry["iou_mean"].append(round(float(np.mean(ious)), 4))
            entry["iou_std"].append(round(float(np.std(ious)), 4))
            for n in contexts:
                entry["per_map"][n].append(round(float(np.mean(per[r][n])), 4))
        print(f"perturb {p:4.1f} m: " + ", ".join(f"{r} IoU {out['rows'][r]['iou_mean'][-1]:.3f}" for r in rows),
              flush=True)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out + ".json").write_text(json.dumps(out, indent=2) + "\n")
    fig, ax = plt.subplots(figsize=(6, 4))
    for r, style in zip(rows, ("s--", "o-")):
        ax.errorbar(out["perturb_m"], out["rows"][r]["iou_mean"], yerr=out["rows"][r]["iou_std"], fmt=style,
                    capsize=3, label={"raw_osm": "Raw OSM", "prior": "MapLite Prior"}[r])
    ax.axhline(0.77, color="0.5", ls=":", label="thesis prior IoU (0.77)")
    ax.set_xlabel("SD map error: peak displacement perturb_m (m)")
    ax.set_ylabel("road-region IoU (30 m swath)")
    ax.set_title(f"Prior IoU vs SD error, {len(seqs)} val / held-out sequences")
    ax.legend()
    fig.savefig(args.out + ".png", dpi=110, bbox_inches="tight")
    print(f"written {args.out}.json, .png")


if __name__ == "__main__":
    main()
