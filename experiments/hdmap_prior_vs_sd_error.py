"""How the MapLite Prior's (and the estimator's) road IoU depends on the SD map's error (thesis 4.3.3, Table 4.2).

The prior is placed relative to the SD map, so its IoU against the true road is bounded by how far
the SD centrelines are from the truth. This replays the hdmap benchmark's Raw OSM and MapLite Prior
rows on the same 10 val / held-out sequences with each map's SD prior re-derived at several
``perturb_m`` (the peak of the smooth displacement field, src.maps.hd_to_sd; the BEV world
uses 8 m) and, with ``--draws N``, for N displacement fields per setting (seed = the map's world
seed + 1000 k; k = 0 is the field the BEV world and the benchmark use), since one field per map
makes the benchmark's prior row a sample of two draws. ``--oracle`` adds the Oracle row (ground-truth
labels -> class distance transforms -> the online estimator, started from that prior): how much of
the SD error the estimator removes. ``--maplite2`` adds MapLite 2.0 itself (the ONNX segmenter ->
the same estimator): the frames' SDT input channel is recomputed from each draw's SD map at the
frame pose with the car-side ``sd_distance_channel`` (the world's own function and settings; the
stored channel is reproduced within 8 mm), the other five channels are the recorded sensor data;
draw k = 0 uses the stored frames as they are. One more row, ``raw_osm_one_lane``, reads the
thesis's Raw OSM literally ("inflating the OpenStreetMap road centerlines a fixed nominal lane
width": one lane width in all, whatever the lane count; the benchmark's Raw OSM gives 3.5 m per
lane and direction), so the thesis's trace accuracies (Raw OSM 0.55, Prior 0.87) can be matched
to an SD error: IoU and trace accuracy are reported for every row.

`python experiments/hdmap_prior_vs_sd_error.py [--perturb 0 2 4 5 6 8] [--draws 1] [--oracle] [--maplite2]
[--out PATH]` -> experiments/results/hdmap_prior_vs_sd_error.{json,png} (or PATH.{json,png})
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
from pathlib import Path
from types import SimpleNamespace

os.environ.setdefault("OMP_NUM_THREADS", "1")
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from omegaconf import OmegaConf  # noqa: E402

from src.sim.bev.sequences import read_sequences  # noqa: E402
from src.maps.hd_to_sd import derive_sd_map  # noqa: E402
from src.maps.hd_raster import LabelRasterizer  # noqa: E402
from src.evaluation.metrics.hdmap import SequenceScorer  # noqa: E402
from src.runtime.maplite2.bev.grid import BevGridSpec  # noqa: E402
from src.runtime.maplite2.bev.sdt import sd_distance_channel  # noqa: E402
from src.evaluation.hdmap import bev_segmenter, evaluate_sequence, load_params, raw_osm_rings  # noqa: E402
from src.runtime.maplite2.hdmap.prior import MapLitePrior  # noqa: E402
from src.tasks.requirements import BEV_SEGMENTER, ensure_checkpoint, ensure_prior  # noqa: E402

ROW_NAMES = {"raw_osm": "Raw OSM", "raw_osm_one_lane": "Raw OSM, one lane width in all",
             "prior": "MapLite Prior", "maplite2": "MapLite 2.0 (segmenter)",
             "oracle": "Oracle (estimator, true labels)"}
DRAW_SEED_STEP = 1000
METRICS = ("iou", "trace_accuracy")


class WithSdChannel:
    """A sequence whose frames' SDT channel (index 5) is drawn from another SD map at the frame poses."""

    def __init__(self, seq, sd, frame_params: dict):
        self._seq, self._sd = seq, sd
        self._spec = BevGridSpec.square(float(frame_params["grid_m"]), frame_params["resolutions"])
        self._clip = float(frame_params["sdt_clip_m"])

    def __getattr__(self, name):
        return getattr(self._seq, name)

    def __len__(self) -> int:
        return len(self._seq)

    def bev(self, i: int) -> np.ndarray:
        frame = self._seq.bev(i).copy()
        frame[5] = sd_distance_channel(self._sd, self._seq.poses[i], self._spec, self._clip)
        return frame


def summary_line(out: dict, row: str) -> str:
    """The last setting's IoU (mean, world draw, range of the draw means) and trace accuracy of a row."""
    iou, trace = out["rows"][row]["iou"], out["rows"][row]["trace_accuracy"]
    return (f"{row} IoU {iou['mean'][-1]:.3f} (world draw {iou['world_draw'][-1]:.3f}, draws "
            f"{iou['draw_mean_min'][-1]:.3f}-{iou['draw_mean_max'][-1]:.3f}) trace {trace['mean'][-1]:.3f}")


def figure(out: dict, rows, n_seqs: int, draws: int, path: str) -> None:
    """IoU and trace accuracy against the SD error (mean +- std over sequences and draws); with one
    setting, each draw's mean against the draw instead."""
    single = len(out["perturb_m"]) == 1
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
    for ax, m, bar, label in zip(axes, METRICS, (0.77, 0.87), ("road-region IoU", "vehicle trace accuracy")):
        for r, style in zip(rows, ("s--", "v:", "o-", "D-", "^-")):
            e = out["rows"][r][m]
            if single:
                ax.plot(range(draws), e["draw_means"][0], style, label=ROW_NAMES[r])
            else:
                ax.errorbar(out["perturb_m"], e["mean"], yerr=e["std"], fmt=style, capsize=3, label=ROW_NAMES[r])
        ax.axhline(bar, color="0.5", ls=":", label=f"thesis prior ({bar})")
        if m == "trace_accuracy":
            ax.axhline(0.55, color="0.7", ls="-.", label="thesis Raw OSM (0.55)")
        ax.set_xlabel(f"SD draw k (peak displacement {out['perturb_m'][0]:g} m; k = 0: the world's)" if single
                      else "SD map error: peak displacement perturb_m (m)")
        ax.set_ylabel(f"{label} (30 m swath)" if m == "iou" else label)
        ax.legend(fontsize=8)
    fig.suptitle(f"Against the SD error: {n_seqs} val / held-out sequences x {draws} SD draws"
                 + (" (mean per draw)" if single else ""))
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def one_lane(sd):
    """The SD map with every edge one lane, one-way: its Raw OSM is the centreline +- half a lane width."""
    return dataclasses.replace(sd, edges=[dataclasses.replace(e, lanes_forward=1, lanes_backward=0, oneway=True)
                                          for e in sd.edges])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--perturb", type=float, nargs="+", default=[0.0, 2.0, 4.0, 5.0, 6.0, 8.0])
    ap.add_argument("--draws", type=int, default=1, help="displacement fields per setting (k = 0: the world's)")
    ap.add_argument("--oracle", action="store_true", help="also run the estimator on ground-truth labels")
    ap.add_argument("--maplite2", action="store_true", help="also run MapLite 2.0 (segmenter + estimator)")
    ap.add_argument("--estimator", type=json.loads, default={},
                    help='overrides of configs/estimator/hdmap.yaml as JSON, e.g. \'{"max_step_m": 7.5}\'')
    ap.add_argument("--data-root", default=str(ROOT / "data" / "bev_synth_osm"))
    ap.add_argument("--prior", default=str(ROOT / "data" / "maplite_prior.json"))
    ap.add_argument("--out", default=str(ROOT / "experiments" / "results" / "hdmap_prior_vs_sd_error"))
    args = ap.parse_args()
    if args.draws < 1:
        ap.error(f"--draws {args.draws}: expected at least 1")
    bench = OmegaConf.load(ROOT / "configs" / "benchmark" / "hdmap.yaml")
    b = OmegaConf.create({"prior": args.prior, "corner_round": None,
                          "estimator_config": str(ROOT / "configs" / "estimator" / "hdmap.yaml"),
                          "estimator": args.estimator,
                          **{k: bench[k] for k in ("raw_osm_lane_width_m", "swath_half_width_m", "eval_resolution_m",
                                                   "delta_max_m")}})
    dataset, contexts, seqs = read_sequences(args.data_root, ("val", "heldout"))
    prior = MapLitePrior.load(ensure_prior(args.prior))       # fitted when missing, as evaluate.py does
    bench_rows = ("raw_osm", "prior") + (("maplite2",) if args.maplite2 else ()) + (("oracle",) if args.oracle else ())
    rows = ("raw_osm", "raw_osm_one_lane") + bench_rows[1:]
    params = load_params(b) if args.oracle or args.maplite2 else None
    segmenter = None
    if args.maplite2:
        runs_dir = ROOT / "logs" / "train" / "runs"             # benchmark=hdmap's runs_dir
        ckpt = ensure_checkpoint(BEV_SEGMENTER, runs_dir / BEV_SEGMENTER, [f"data.root={args.data_root}"])
        seg = SimpleNamespace(checkpoint=str(ckpt), runs_dir=str(runs_dir), threads=1)
        segmenter, _ = bev_segmenter(seg, dataset.resolution_m)
    labellers = {n: LabelRasterizer(c.hd) for n, c in contexts.items()}
    out = {"perturb_m": [], "draws": args.draws, "draw_seed_step": DRAW_SEED_STEP, "maps": sorted(contexts),
           "sequences": len(seqs), "rows": {}}
    for p in args.perturb:
        # per[metric][row][map][draw] = the values of that map's sequences
        per = {m: {r: {n: [[] for _ in range(args.draws)] for n in contexts} for r in rows} for m in METRICS}
        for k in range(args.draws):
            sds = {n: derive_sd_map(c.hd, perturb_m=p, seed=c.seed + DRAW_SEED_STEP * k) for n, c in contexts.items()}
            for seq in seqs:
                sd = sds[seq.map_name]
                ctx_p = dataclasses.replace(contexts[seq.map_name], sd=sd)
                frames = seq if k == 0 or not args.maplite2 else WithSdChannel(seq, sd, ctx_p.generator["frame"])
                res, _ = evaluate_sequence(frames, ctx_p, prior, bench_rows, b, dataset.resolution_m,
                                           labellers[seq.map_name], segmenter=segmenter, params=params)
                scorer = SequenceScorer.build(labellers[seq.map_name], seq.path, float(b.swath_half_width_m),
                                              float(b.eval_resolution_m))
                res["metrics"]["raw_osm_one_lane"] = scorer.score(raw_osm_rings(one_lane(sd),
                                                                                float(b.raw_osm_lane_width_m)))
                for m in METRICS:
                    for r in rows:
                        per[m][r][seq.map_name][k].append(res["metrics"][r][m])
        out["perturb_m"].append(p)
        for r in rows:
            entry = out["rows"].setdefault(r, {})
            for m in METRICS:
                vals = per[m][r]
                draw_means = [np.mean([v for n in contexts for v in vals[n][k]]) for k in range(args.draws)]
                allv = [v for n in contexts for d in vals[n] for v in d]
                e = entry.setdefault(m, {"mean": [], "std": [], "world_draw": [], "draw_mean_min": [],
                                         "draw_mean_max": [], "draw_means": [], "per_map": {n: [] for n in contexts}})
                e["draw_means"].append([round(float(v), 4) for v in draw_means])
                e["mean"].append(round(float(np.mean(allv)), 4))
                e["std"].append(round(float(np.std(allv)), 4))
                e["world_draw"].append(round(float(draw_means[0]), 4))
                e["draw_mean_min"].append(round(float(np.min(draw_means)), 4))
                e["draw_mean_max"].append(round(float(np.max(draw_means)), 4))
                for n in contexts:
                    e["per_map"][n].append(round(float(np.mean([v for d in vals[n] for v in d])), 4))
        print(f"perturb {p:4.1f} m: " + ", ".join(summary_line(out, r) for r in rows), flush=True)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out + ".json").write_text(json.dumps(out, indent=2) + "\n")
    figure(out, rows, len(seqs), args.draws, args.out + ".png")
    print(f"written {args.out}.json, .png")


if __name__ == "__main__":
    main()
