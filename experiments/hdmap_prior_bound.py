"""What road IoU any prior placed on the SD map can reach at a given SD error (thesis 4.3.3, Table 4.2).

The MapLite prior (thesis 4.3.3 "HD Map Initialization") is built from the SD map alone, so the SD
map's error is in it. This measures how much of the hdmap benchmark's prior row any prior of that
kind could recover, on the benchmark's 10 val / held-out sequences, per SD error ``perturb_m`` (the
peak of the smooth displacement field of src.maps.hd_to_sd; the BEV world uses 8 m) and over
``--draws`` fields per setting (seed = the map's world seed + 1000 k, as
hdmap_prior_vs_sd_error.py; k = 0 is the world's):
- ``prior``: the MapLite prior, as the benchmark's prior row;
- ``prior_widths``: the prior with every lateral width (boundary offsets, port half-widths)
  scaled by s, for each s in ``--scales`` (src.evaluation.hdmap_bound.widened): wider roads hedge
  against the unknown offset;
  ``best_scale`` is the s with the highest mean IoU, ``oracle_scale`` takes the best s of each
  sequence and draw from the ground truth (an optimistic bound for the family);
- ``truth_moved``: the ground-truth road region moved with the SD map's own displacement field,
  i.e. the true HD map expressed exactly relative to the SD map (every parameter of every knot,
  port and corner right): the bound of a perfect SD-relative prior. A cell p of it is road when
  the truth is road at q with q + d(q) = p (src.evaluation.metrics.hdmap.moved_ground_truth).

`python experiments/hdmap_prior_bound.py [--perturb 0 2 4 6 8 10] [--draws 8] [--scales ...]`
-> experiments/results/hdmap_prior_bound.{json,png}. Needs `world=bev_osm` and the MapLite prior.
"""

from __future__ import annotations

import argparse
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

from src.sim.bev.sequences import read_sequences  # noqa: E402
from src.maps.hd_raster import LabelRasterizer  # noqa: E402
from src.maps.hd_to_sd import derive_sd_map, sd_error_field  # noqa: E402
from src.evaluation.hdmap_bound import widened  # noqa: E402
from src.evaluation.metrics.hdmap import SequenceScorer, moved_ground_truth  # noqa: E402
from src.runtime.maplite2.hdmap.prior import MapLitePrior  # noqa: E402
from src.runtime.maplite2.hdmap.render import render  # noqa: E402
from src.utils.paths import display_path  # noqa: E402

DRAW_SEED_STEP = 1000            # as hdmap_prior_vs_sd_error.py: draw k uses the world seed + 1000 k


def summarise(values: np.ndarray) -> dict:
    """Mean over sequences and draws, the world draw's mean, and the range of the draw means."""
    per_draw = values.mean(axis=1)
    return {"mean": round(float(values.mean()), 4), "std": round(float(values.std()), 4),
            "min": round(float(values.min()), 4), "world_draw": round(float(per_draw[0]), 4),
            "draw_mean_min": round(float(per_draw.min()), 4), "draw_mean_max": round(float(per_draw.max()), 4)}


def one_setting(perturb: float, draws: int, scales, contexts, seqs, prior, scorers, labellers) -> dict:
    """Every row's IoU and trace accuracy at one SD error, over ``draws`` fields."""
    n = len(seqs)
    widths = {m: np.zeros((draws, n, len(scales))) for m in ("iou", "trace_accuracy")}
    moved = {m: np.zeros((draws, n)) for m in ("iou", "trace_accuracy")}
    for k in range(draws):
        for name, ctx in contexts.items():
            seed = ctx.seed + DRAW_SEED_STEP * k
            model, _ = prior.model_for(derive_sd_map(ctx.hd, perturb_m=perturb, seed=seed))
            field = sd_error_field(ctx.hd, perturb_m=perturb, seed=seed)
            for i, seq in enumerate(seqs):
                if seq.map_name != name:
                    continue
                sc = scorers[i]
                for j, s in enumerate(scales):
                    r = sc.score(render(widened(model, s)).road_region())
                    for m in widths:
                        widths[m][k, i, j] = r[m]
                r = sc.score_mask(moved_ground_truth(labellers[name], sc.grid, field))
                for m in moved:
                    moved[m][k, i] = r[m]
    one = list(scales).index(1.0)
    best = int(np.argmax(widths["iou"].mean(axis=(0, 1))))
    pick = np.argmax(widths["iou"], axis=2)       # per sequence and draw, from the ground truth
    oracle = {m: np.take_along_axis(widths[m], pick[..., None], axis=2)[..., 0] for m in widths}
    return {
        "prior": {m: summarise(widths[m][..., one]) for m in widths},
        "prior_widths": {f"{s:g}": {m: summarise(widths[m][..., j]) for m in widths} for j, s in enumerate(scales)},
        "best_scale": {"scale": float(scales[best]), **{m: summarise(widths[m][..., best]) for m in widths}},
        "oracle_scale": {m: summarise(oracle[m]) for m in oracle},
        "truth_moved": {m: summarise(moved[m]) for m in moved},
    }


def figure(out: dict, path: str) -> None:
    """IoU and trace accuracy of each row against the SD error, with the thesis's prior numbers."""
    p = out["perturb_m"]
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
    rows = (("prior", "MapLite prior"), ("best_scale", "prior, best common width scale"),
            ("oracle_scale", "prior, width scale picked per sequence from the truth"),
            ("truth_moved", "true map placed on the SD map (perfect parameters)"))
    for ax, m, bar, label in zip(axes, ("iou", "trace_accuracy"), (0.77, 0.87),
                                 ("road-region IoU (30 m swath)", "vehicle trace accuracy")):
        for (key, name), style in zip(rows, ("o-", "s--", "v:", "D-")):
            ax.errorbar(p, [s[key][m]["mean"] for s in out["settings"]], yerr=[s[key][m]["std"] for s in
                        out["settings"]], fmt=style, capsize=3, label=name)
        ax.axhline(bar, color="0.5", ls=":", label=f"thesis prior ({bar})")
        ax.set_xlabel("SD map error: peak displacement perturb_m (m; the BEV world's: 8)")
        ax.set_ylabel(label)
        ax.legend(fontsize=8)
    fig.suptitle(f"What a prior on the SD map can reach: {out['sequences']} val / held-out sequences x "
                 f"{out['draws']} SD draws")
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--perturb", type=float, nargs="+", default=[0.0, 2.0, 4.0, 6.0, 8.0, 10.0])
    ap.add_argument("--draws", type=int, default=8, help="displacement fields per setting (k = 0: the world's)")
    ap.add_argument("--scales", type=float, nargs="+", default=[0.8, 1.0, 1.2, 1.4, 1.6, 2.0])
    ap.add_argument("--data-root", default=str(ROOT / "data" / "bev_synth_osm"))
    ap.add_argument("--prior", default=str(ROOT / "data" / "maplite_prior.json"))
    ap.add_argument("--out", default=str(ROOT / "experiments" / "results" / "hdmap_prior_bound"))
    args = ap.parse_args()
    if args.draws < 1:
        ap.error(f"--draws {args.draws}: expected at least 1")
    if 1.0 not in args.scales:
        ap.error(f"--scales {args.scales}: expected 1 among them (the prior itself)")
    if min(args.perturb) < 0:
        ap.error(f"--perturb {args.perturb}: expected peak displacements >= 0 m")
    if not Path(args.prior).is_file():
        sys.exit(f"{args.prior}: no MapLite prior; fit it with `python train.py model=maplite_prior`")
    bench = OmegaConf.load(ROOT / "configs" / "benchmark" / "hdmap.yaml")
    half, res = float(bench.swath_half_width_m), float(bench.eval_resolution_m)
    _, contexts, seqs = read_sequences(args.data_root, ("val", "heldout"))
    prior = MapLitePrior.load(args.prior)
    labellers = {n: LabelRasterizer(c.hd) for n, c in contexts.items()}
    scorers = [SequenceScorer.build(labellers[s.map_name], s.path, half, res) for s in seqs]
    out = {"perturb_m": [], "draws": args.draws, "draw_seed_step": DRAW_SEED_STEP, "scales": args.scales,
           "maps": sorted(contexts), "sequences": len(seqs), "swath_half_width_m": half, "eval_resolution_m": res,
           "prior_file": display_path(args.prior), "settings": []}
    for p in args.perturb:
        r = one_setting(p, args.draws, args.scales, contexts, seqs, prior, scorers, labellers)
        out["perturb_m"].append(p)
        out["settings"].append(r)
        print(f"perturb {p:4.1f} m IoU: prior {r['prior']['iou']['mean']:.3f}, widths x{r['best_scale']['scale']:g} "
              f"{r['best_scale']['iou']['mean']:.3f}, oracle scale {r['oracle_scale']['iou']['mean']:.3f}, "
              f"truth moved {r['truth_moved']['iou']['mean']:.3f} (trace {r['truth_moved']['trace_accuracy']['mean']:.3f})",
              flush=True)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out + ".json").write_text(json.dumps(out, indent=2) + "\n")
    figure(out, args.out + ".png")
    print(f"written {args.out}.json, .png")


if __name__ == "__main__":
    main()
