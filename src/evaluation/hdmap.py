"""Thesis Table 4.2 and Fig. 4-6: `python evaluate.py benchmark=hdmap` (thesis 4.4.1, 4.4.3).

Every sequence (one intersection traversal of a val / heldout map of the BEV world, never used to
fit the prior or train the segmenter; src.sim.bev.sequences) starts from the MapLite prior of its
map's SD prior (the same SD map the SDT channel was computed from) and is scored by
src.evaluation.metrics.hdmap (vehicle trace accuracy, road-region IoU in the swath). Rows:

- ``raw_osm``: the SD centrelines inflated by ``raw_osm_lane_width_m`` per lane on each side
  (thesis "inflating the OpenStreetMap road centerlines a fixed nominal lane width"; right of a
  two-way edge its forward lanes, left its backward lanes; a one-way edge n / 2 lanes each side);
- ``prior``: the MapLite prior model (src.runtime.maplite2.hdmap.prior) rendered before any sensor data;
- ``maplite2``: per frame the ONNX segmenter (src.runtime.maplite2.segmentation.segmenter on the
  ``checkpoint`` of benchmark=bev_segmentation) -> occlusion-aware
  class distance transforms (road, intersection, lane line; delta_max) -> the online estimator
  (src.runtime.maplite2.hdmap.estimator) at the frame's ground-truth pose;
- ``oracle``: the same estimator fed the ground-truth labels' distance transforms.

Writes to ``output_dir``: ``hdmap.json`` ({row: {"trace_accuracy": [mean, std], "iou": [mean,
std]}} plus "sequences" (per-sequence rows), "maps" (per-map means), "settings", "runtime"),
``hdmap_table.md`` and ``hdmap_fig4_6.png`` (per sequence: SD prior, MapLite prior, BEV intensity,
road distance transform, posterior over the ground truth). The prior file and the segmenter
checkpoint are read as they are: ``python evaluate.py benchmark=hdmap`` fits the prior
(``train.py model=maplite_prior``) and trains the segmenter (``train.py model=bev_deeplab``, for
the maplite2 row) first when they are missing (src/tasks/requirements.py).

The bound of the prior row (ours): ``truth_on_sd`` in ``hdmap.json`` (same shape as a row, per
sequence under "bound") scores the ground truth moved by the SD map's own error field
(src.maps.hd_to_sd.sd_error_field, src.evaluation.metrics.hdmap.moved_ground_truth), i.e.
the true HD map expressed exactly relative to the SD map, which is what a prior with every
parameter right draws (a prior can beat it only by hedging its widths, and by little:
experiments/hdmap_prior_bound.py). It is not a Table 4.2 row; it says how much of the prior row's
gap to 1 is the SD map's error rather than the prior.

Intersection corners (ours, beyond the thesis's straight port-to-port lines, 4.4.3): every model
(prior and posteriors) is rendered with the corner shape ``corner_round`` (src.runtime.maplite2.hdmap.render;
0 = the thesis's chords), the prior file's value unless ``benchmark.corner_round`` overrides it.
A prior file holding the per-corner type (src.runtime.maplite2.hdmap.prior, ours, beyond the thesis) gives
per-corner models instead (one k per corner in Theta, estimated online); a number in
``benchmark.corner_round`` forces the global model with that k, exactly as before that type existed.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from omegaconf import OmegaConf
from rich.console import Console
from rich.table import Table as RichTable

from src.data.bev.frames import CLASSES, IGNORE_INDEX
from src.sim.bev.sequences import MapContext, Sequence, read_sequences
from src.maps.hd_raster import LabelRasterizer
from src.maps.sd_map import SDMap
from src.evaluation.metrics.hdmap import SequenceScorer, moved_ground_truth
from src.runtime.maplite2.hdmap.estimator import HDMapEstimator, HDMapEstimatorParams, load_estimator_params
from src.runtime.maplite2.hdmap.model import HDMapModel, nominal_layout
from src.runtime.maplite2.hdmap.prior import MapLitePrior
from src.runtime.maplite2.hdmap.render import render
from src.utils.atomic import atomic_write_text
from src.utils.config import from_mapping
from src.utils.paths import display_path

console = Console()
ROWS = ("raw_osm", "prior", "maplite2", "oracle")
ROW_NAMES = {"raw_osm": "Raw OSM", "prior": "MapLite Prior", "maplite2": "MapLite 2.0", "oracle": "Oracle"}
METRICS = ("trace_accuracy", "iou")
BOUND = "truth_on_sd"   # ours: the true map placed on the SD map (module doc), not a row of Table 4.2
BOUND_NAME = "True map placed on the SD map (every prior parameter right)"
# thesis Table 4.2: mean (std) over its 10 validation sequences
THESIS = {"raw_osm": {"trace_accuracy": [0.55, 0.40], "iou": [0.59, 0.13]},
          "prior": {"trace_accuracy": [0.87, 0.18], "iou": [0.77, 0.04]},
          "maplite2": {"trace_accuracy": [0.98, 0.04], "iou": [0.88, 0.04]},
          "oracle": {"trace_accuracy": [0.99, 0.01], "iou": [0.89, 0.05]}}
DT_CLASSES = ("road", "intersection", "lane_line")   # thesis Table 4.1: the classes the estimator scores
ARC_STEPS = 6                                        # ours: points on each rounded outer corner of Raw OSM


# ---------------------------------------------------------------- Raw OSM
def _fan(centre, n0, n1, radius) -> np.ndarray | None:
    """The wedge between normals n0 and n1 at a polyline vertex (rounded), or None when they agree."""
    a0, a1 = np.arctan2(n0[1], n0[0]), np.arctan2(n1[1], n1[0])
    d = (a1 - a0 + np.pi) % (2 * np.pi) - np.pi
    if abs(d) < 1e-6 or radius <= 0:
        return None
    ang = a0 + np.linspace(0.0, d, ARC_STEPS)
    return np.concatenate([centre[None], centre + radius * np.stack([np.cos(ang), np.sin(ang)], 1)])


def raw_osm_rings(sd: SDMap, lane_width_m: float) -> list[np.ndarray]:
    """Road region of the SD map's centrelines inflated by the nominal lane width (module doc): per
    segment a quad, per vertex the wedges that close the outside of each bend."""
    if not lane_width_m > 0:
        raise ValueError(f"raw_osm_lane_width_m: {lane_width_m}; expected a positive lane width in metres")
    rings = []
    for e in sd.edges:
        f = e.lanes_forward if e.lanes_forward and e.lanes_forward > 0 else 1
        b = e.lanes_backward if e.lanes_backward is not None and e.lanes_backward >= 0 else (0 if e.oneway else 1)
        right, left, _ = nominal_layout(f, b)
        r, l = right * lane_width_m, left * lane_width_m
        p = np.asarray(e.polyline, float)
        d = np.diff(p, axis=0)
        n = np.linalg.norm(d, axis=1)
        keep = n > 1e-9
        p0, p1, d, n = p[:-1][keep], p[1:][keep], d[keep], n[keep]
        normal = np.stack([-d[:, 1], d[:, 0]], 1) / n[:, None]    # left normals
        for a, c, nn in zip(p0, p1, normal):
            rings.append(np.array([a + l * nn, c + l * nn, c - r * nn, a - r * nn]))
        for k in range(1, len(normal)):
            for fan in (_fan(p0[k], normal[k - 1], normal[k], l), _fan(p0[k], -normal[k - 1], -normal[k], r)):
                if fan is not None:
                    rings.append(fan)
    return rings


# ---------------------------------------------------------------- per frame
def class_dts(labels: np.ndarray, valid: np.ndarray, resolution: float, delta_max: float) -> dict[str, np.ndarray]:
    """{road, intersection, lane_line}: occlusion-aware signed DTs (m, NaN = no data) of a label image."""
    from src.runtime.maplite2.distance_transforms import class_distance_transforms

    lab = np.where(valid, labels, 0).astype(np.int64)
    ids = tuple(CLASSES.index(c) for c in DT_CLASSES)
    out = class_distance_transforms(lab, valid, n_classes=len(CLASSES), resolution=resolution,
                                    delta_max=delta_max, classes=ids)
    return {c: out[i] for i, c in enumerate(DT_CLASSES)}


@dataclass(frozen=True)
class HDMapBenchmarkParams:
    """The keys of configs/benchmark/hdmap.yaml (its comments say what each means)."""

    name: str
    data_root: str
    splits: tuple
    maps: tuple | None
    rows: tuple
    prior: str
    prior_train_overrides: tuple
    runs_dir: str
    checkpoint: str | None
    train_overrides: tuple
    threads: int
    estimator_config: str | None
    estimator: dict
    corner_round: float | None
    raw_osm_lane_width_m: float
    swath_half_width_m: float
    eval_resolution_m: float
    delta_max_m: float
    figure_sequences: int
    output_dir: str


def load_params(b) -> HDMapEstimatorParams:
    """HDMapEstimatorParams from ``estimator_config`` (configs/estimator/hdmap.yaml; defaults if
    absent) updated by the benchmark's ``estimator`` overrides, by the estimator's own loader."""
    values, where = {}, "benchmark.estimator"
    path = b.estimator_config
    if path and Path(path).is_file():
        values, where = OmegaConf.to_container(OmegaConf.load(path), resolve=True) or {}, str(path)
    values.update(dict(b.estimator or {}))
    return load_estimator_params(values or None, where)


@dataclass
class Figure:
    """What the Fig. 4-6 row of one sequence shows, kept from its run."""

    frame: int
    prior: HDMapModel
    posterior: HDMapModel | None = None
    posterior_row: str = ""
    road_dt: np.ndarray | None = None


@dataclass
class RowRun:
    rings: list
    model: HDMapModel | None = None
    updates: dict = field(default_factory=dict)
    road_dt: np.ndarray | None = None
    seconds: float = 0.0


def run_estimator(seq: Sequence, prior_model: HDMapModel, params, source: str, resolution: float,
                  delta_max: float, segmenter=None, figure_frame: int = -1) -> RowRun:
    """Drive one sequence from the prior: per frame labels (segmenter, or ground truth for the
    oracle) -> class DTs -> ``HDMapEstimator.update`` at the frame pose."""
    t0 = time.process_time()
    est = HDMapEstimator(prior_model.copy_values(prior_model.mean, prior_model.var), params)
    ok, skipped, in_view, seconds, cpu, messages, road_dt = 0, 0, [], [], [], [], None
    for i in range(len(seq)):
        if source == "oracle":
            labels = seq.labels(i)
            valid = labels != IGNORE_INDEX
        else:
            out = segmenter(seq.bev(i))
            if not out.ok:
                skipped += 1
                messages.append(f"frame {int(seq.frames[i])}: segmenter: {out.reason}")
                continue
            labels, valid = out.labels, out.valid
        dts = class_dts(labels, valid, resolution, delta_max)
        if i == figure_frame:
            road_dt = dts["road"]
        rep = est.update(dts, resolution, tuple(float(v) for v in seq.poses[i]))
        ok += bool(rep.ok)
        in_view.append(int(rep.n_in_view))
        seconds.append(float(rep.seconds))
        cpu.append(float(getattr(rep, "cpu_seconds", np.nan)))
        if not rep.ok:
            messages.append(f"frame {int(seq.frames[i])}: {rep.message}")
    model = est.model
    updates = {"frames": len(seq), "ok": ok, "skipped": skipped,
               "in_view_median": float(np.median(in_view)) if in_view else 0.0,
               "update_ms_median": round(1e3 * float(np.median(seconds)), 2) if seconds else None,
               "update_cpu_ms_median": round(1e3 * float(np.median(cpu)), 2) if cpu else None,
               "messages": messages[:5]}
    return RowRun(render(model).road_region(), model, updates, road_dt, time.process_time() - t0)


def figure_frame(seq: Sequence, sd: SDMap) -> int:
    """The sequence's frame nearest to an SD intersection node (the middle frame when there is none)."""
    deg = sd.degree()
    nodes = np.array([n.xy for n in sd.nodes.values() if deg.get(n.id, 0) >= 3]).reshape(-1, 2)
    if not len(nodes):
        return len(seq) // 2
    d = np.linalg.norm(seq.poses[:, None, :2] - nodes[None], axis=2).min(1)
    return int(np.argmin(d))


def evaluate_sequence(seq: Sequence, ctx: MapContext, prior: MapLitePrior, rows, b, resolution: float,
                      labeller: LabelRasterizer | None = None, segmenter=None, params=None,
                      sd_field=None) -> tuple[dict, Figure]:
    """Score every row on one sequence; returns its result row and its figure material. With
    ``sd_field`` (the displacement that made ``ctx.sd``) also the true map placed on the SD map
    (module doc) under ``result["bound"]``."""
    scorer = SequenceScorer.build(labeller or ctx.hd, seq.path, float(b.swath_half_width_m),
                                  float(b.eval_resolution_m))
    if b.corner_round is not None:   # override of the prior's corner shapes: one global k
        prior_model, warnings = prior.model_for(ctx.sd, corner_params=False)
        prior_model = prior_model.copy_values(prior_model.mean, prior_model.var, corner_round=b.corner_round)
    else:
        prior_model, warnings = prior.model_for(ctx.sd)
    k = figure_frame(seq, ctx.sd)
    fig = Figure(k, prior_model)
    result = {"sequence": seq.name, "map": seq.map_name, "split": seq.split, "drive": seq.drive,
              "frames": len(seq), "path_m": round(float(np.linalg.norm(np.diff(seq.path, axis=0), axis=1).sum()), 1),
              "path_source": seq.path_source, "prior_warnings": warnings, "metrics": {}, "updates": {},
              "cpu_s": {}}
    for row in rows:
        t0 = time.process_time()
        if row == "raw_osm":
            run = RowRun(raw_osm_rings(ctx.sd, float(b.raw_osm_lane_width_m)))
        elif row == "prior":
            run = RowRun(render(prior_model).road_region(), prior_model)
        elif row in ("maplite2", "oracle"):
            run = run_estimator(seq, prior_model, params, row, resolution, float(b.delta_max_m),
                                segmenter if row == "maplite2" else None, k)
            result["updates"][row] = run.updates
            if fig.posterior is None or row == "maplite2":
                fig.posterior, fig.posterior_row = run.model, row
                fig.road_dt = run.road_dt
        else:
            raise ValueError(f"benchmark.rows: {row!r}; expected some of {list(ROWS)}")
        result["metrics"][row] = {m: round(v, 4) for m, v in scorer.score(run.rings).items()}
        result["cpu_s"][row] = round(time.process_time() - t0, 2)
    if sd_field is not None:
        moved = moved_ground_truth(labeller or ctx.hd, scorer.grid, sd_field)
        result["bound"] = {BOUND: {m: round(v, 4) for m, v in scorer.score_mask(moved).items()}}
    if fig.road_dt is None:   # no estimator row: the figure shows the ground truth's road DT
        lab = seq.labels(k)
        fig.road_dt = class_dts(lab, lab != IGNORE_INDEX, resolution, float(b.delta_max_m))["road"]
    return result, fig


def summarise(results: list[dict], rows) -> dict:
    """{row: {metric: [mean, std]}} over the sequences (population std, as a spread of the sequences)."""
    out = {}
    for row in rows:
        vals = {m: np.array([r["metrics"][row][m] for r in results]) for m in METRICS}
        out[row] = {m: [round(float(v.mean()), 4), round(float(v.std()), 4)] for m, v in vals.items()}
    return out


def summarise_bound(results: list[dict]) -> dict:
    """{BOUND: {metric: [mean, std]}} over the sequences that carry the bound ({} when none does)."""
    have = [r for r in results if BOUND in r.get("bound", {})]
    if not have:
        return {}
    vals = {m: np.array([r["bound"][BOUND][m] for r in have]) for m in METRICS}
    return {BOUND: {m: [round(float(v.mean()), 4), round(float(v.std()), 4)] for m, v in vals.items()}}


# ---------------------------------------------------------------- setup
def bev_segmenter(b: HDMapBenchmarkParams, resolution: float):
    """The ONNX runtime segmenter of the trained BEV DeepLabv3 (``checkpoint``), as benchmark=bev_segmentation."""
    from src.evaluation.bev_segmentation import segmenter_checkpoint
    from src.learning.bev_segmentation.module import BevSegmentationModule
    from src.learning.onnx_export import export_onnx
    from src.runtime.maplite2.segmentation.segmenter import BevSegmenter

    ckpt = segmenter_checkpoint(b.checkpoint)
    module = BevSegmentationModule.load_from_checkpoint(str(ckpt), map_location="cpu").eval()
    onnx_path = Path(b.runs_dir) / "hdmap_benchmark" / "bev_deeplab.onnx"
    export_onnx(module, module.example_input_array, onnx_path, *module.onnx_io_names(),
                metadata=module.onnx_metadata(), check_batch_sizes=(1,))
    return BevSegmenter(onnx_path, resolution_m=resolution, threads=int(b.threads)), display_path(ckpt)


def run_benchmark(**benchmark) -> dict:
    """`python evaluate.py benchmark=hdmap`: the keys of its config, see HDMapBenchmarkParams."""
    from src.learning.torch_threads import torch_threads

    b = from_mapping(HDMapBenchmarkParams, benchmark, "configs/benchmark/hdmap.yaml")
    with torch_threads(b.threads):
        return _run(b)


def _run(b: HDMapBenchmarkParams) -> dict:
    wall0, cpu0 = time.time(), time.process_time()
    rows = [str(r) for r in b.rows]
    bad = [r for r in rows if r not in ROWS]
    if bad:
        raise ValueError(f"benchmark.rows: {bad} unknown; expected some of {list(ROWS)}")
    dataset, contexts, seqs = read_sequences(b.data_root, tuple(b.splits), list(b.maps) if b.maps else None)
    if not seqs:
        raise ValueError(f"{b.data_root}: no sequence in splits {list(b.splits)}")
    prior = MapLitePrior.load(b.prior)
    trained_on = set(prior.provenance.get("train_maps") or {})
    leak = sorted(trained_on & set(contexts))
    if leak:
        raise ValueError(f"{b.prior}: fitted on {leak}, which this benchmark evaluates; expected val / heldout "
                         "maps the prior never saw (provenance.train_maps)")
    params = load_params(b) if {"maplite2", "oracle"} & set(rows) else None
    segmenter, ckpt = bev_segmenter(b, dataset.resolution_m) if "maplite2" in rows else (None, None)
    labellers = {n: LabelRasterizer(c.hd) for n, c in contexts.items()}
    results, figures = [], []
    for seq in seqs:
        ctx = contexts[seq.map_name]
        res, fig = evaluate_sequence(seq, ctx, prior, rows, b, dataset.resolution_m, labellers[seq.map_name],
                                     segmenter, params, sd_field=ctx.sd_error_field())
        results.append(res)
        figures.append((seq, fig))
        console.print(f"  {seq.name}: " + ", ".join(
            f"{r} {res['metrics'][r]['trace_accuracy']:.3f}/{res['metrics'][r]['iou']:.3f}" for r in rows))
    report = {**summarise(results, rows), **summarise_bound(results)}
    per_map = {n: {**summarise([r for r in results if r["map"] == n], rows),
                   **summarise_bound([r for r in results if r["map"] == n]), "sequences":
                   sum(r["map"] == n for r in results), "split": contexts[n].split} for n in contexts}
    report.update({
        "sequences": results, "maps": per_map,
        "settings": {"data_root": display_path(b.data_root), "splits": list(b.splits), "rows": rows,
                     "std": "population (ddof 0) over the sequences",
                     "prior": display_path(b.prior), "prior_train_maps": sorted(trained_on),
                     "raw_osm_lane_width_m": float(b.raw_osm_lane_width_m),
                     "swath_half_width_m": float(b.swath_half_width_m), "eval_resolution_m": float(b.eval_resolution_m),
                     "delta_max_m": float(b.delta_max_m), "segmenter_checkpoint": ckpt,
                     "corner_round": (float(b.corner_round) if b.corner_round is not None
                                      else "prior file (per corner)" if prior.has_corner_params
                                      else f"prior file ({prior.corner_round:g})"),
                     "estimator": _params_dict(params), "sd_seeds": {n: c.seed for n, c in contexts.items()}},
        "runtime": {"wall_s": round(time.time() - wall0, 1), "cpu_s": round(time.process_time() - cpu0, 1)},
        "thesis": THESIS})
    out_dir = Path(b.output_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out_dir / "hdmap.json", json.dumps(report, indent=2) + "\n")
    atomic_write_text(out_dir / "hdmap_table.md", table_markdown(report, rows))
    figure(out_dir / "hdmap_fig4_6.png", figures[: int(b.figure_sequences)], contexts, labellers, dataset.resolution_m)
    _print(report, rows)
    console.print(f"written {out_dir / 'hdmap.json'}, hdmap_table.md, hdmap_fig4_6.png")
    return report


def _params_dict(params) -> dict | None:
    if params is None:
        return None
    from dataclasses import asdict, is_dataclass

    return json.loads(json.dumps(asdict(params) if is_dataclass(params) else vars(params), default=str))


# ---------------------------------------------------------------- outputs
def _cell(v) -> str:
    return f"{v[0]:.2f} ({v[1]:.2f})"


def table_markdown(report: dict, rows) -> str:
    n = len(report["sequences"])
    s = report["settings"]
    lines = [f"# Thesis Table 4.2 on the BEV world's held-out real HD maps ({n} sequences)", "",
             "Mean (std) over sequences; thesis Table 4.2 (10 real sequences) in the last two columns.", "",
             "| | Vehicle Trace Accuracy | IOU Road Regions | thesis trace | thesis IOU |", "|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {ROW_NAMES[r]} | {_cell(report[r]['trace_accuracy'])} | {_cell(report[r]['iou'])} | "
                     f"{_cell(THESIS[r]['trace_accuracy'])} | {_cell(THESIS[r]['iou'])} |")
    if BOUND in report:
        lines.append(f"| {BOUND_NAME} | {_cell(report[BOUND]['trace_accuracy'])} | {_cell(report[BOUND]['iou'])} "
                     "| | |")
    lines += ["", "Per map (mean (std) trace / IoU):", "", "| map | split | sequences | "
              + " | ".join(ROW_NAMES[r] for r in rows) + " |", "|---|---|---|" + "---|" * len(rows)]
    for name, m in report["maps"].items():
        lines.append(f"| {name} | {m['split']} | {m['sequences']} | " + " | ".join(
            f"{_cell(m[r]['trace_accuracy'])} / {_cell(m[r]['iou'])}" for r in rows) + " |")
    lines += ["", "Per sequence (trace / IoU):", "", "| sequence | frames | path m | "
              + " | ".join(ROW_NAMES[r] for r in rows) + " |", "|---|---|---|" + "---|" * len(rows)]
    for q in report["sequences"]:
        lines.append(f"| {q['sequence']} | {q['frames']} | {q['path_m']} | " + " | ".join(
            f"{q['metrics'][r]['trace_accuracy']:.3f} / {q['metrics'][r]['iou']:.3f}" for r in rows) + " |")
    note = (f"Swath: cells within {s['swath_half_width_m']} m of the driven path (a "
            f"{2 * s['swath_half_width_m']:.0f} m swath), {s['eval_resolution_m']} m cells; Raw OSM lane width "
            f"{s['raw_osm_lane_width_m']} m; prior {s['prior']} (fitted on {', '.join(s['prior_train_maps'])}); "
            f"intersection corners k = {s.get('corner_round', 0)} (0 = the thesis's straight chords); "
            f"run {report['runtime']['wall_s']} s wall, {report['runtime']['cpu_s']} s CPU.")
    lines += ["", note, ""]
    return "\n".join(lines)


def _print(report: dict, rows) -> None:
    table = RichTable(title=f"HD map estimation, {len(report['sequences'])} sequences (thesis Table 4.2 in brackets)")
    for col in ("", "vehicle trace accuracy", "IoU road regions"):
        table.add_column(col)
    for r in rows:
        table.add_row(ROW_NAMES[r], f"{_cell(report[r]['trace_accuracy'])} [{_cell(THESIS[r]['trace_accuracy'])}]",
                      f"{_cell(report[r]['iou'])} [{_cell(THESIS[r]['iou'])}]")
    if BOUND in report:
        table.add_row(BOUND_NAME, _cell(report[BOUND]["trace_accuracy"]), _cell(report[BOUND]["iou"]))
    console.print(table)


def _uv(pts: np.ndarray) -> np.ndarray:
    """Vehicle-frame (x forward, y left) -> plot (right, up)."""
    return np.stack([-pts[:, 1], pts[:, 0]], axis=1)


def _draw_model(ax, model: HDMapModel, pose, colour_road, colour_x="#f08c1a", lines=True) -> None:
    from matplotlib.patches import Polygon

    r = render(model, frame=pose)
    for ring in r.roads:
        ax.add_patch(Polygon(_uv(ring), closed=True, fc=colour_road, ec="k", lw=0.5, alpha=0.55))
    for ring in r.intersections:
        ax.add_patch(Polygon(_uv(ring), closed=True, fc=colour_x, ec="k", lw=0.5, alpha=0.55))
    if lines:
        for ln in r.lane_lines:
            uv = _uv(ln)
            ax.plot(uv[:, 0], uv[:, 1], color="#ffd400", lw=1.0)


def _sd_lines(ax, sd: SDMap, pose) -> None:
    from src.geometry import se2

    for e in sd.edges:
        uv = _uv(se2.to_frame(np.asarray(pose, float), np.asarray(e.polyline, float)))
        ax.plot(uv[:, 0], uv[:, 1], color="#1f4fd8", lw=1.5)


def figure(path: Path, items, contexts: dict, labellers: dict, resolution: float) -> None:
    """Fig. 4-6 style: per sequence SD prior, MapLite prior, BEV intensity, road DT, posterior over the GT."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not items:
        return
    fig, axes = plt.subplots(len(items), 5, figsize=(20, 4.1 * len(items)), dpi=90, squeeze=False)
    titles = ("SD prior (OSM-like) over GT", "MapLite prior", "BEV intensity", "road distance transform [m]",
              "posterior over GT")
    for row, (seq, f) in zip(axes, items):
        ctx = contexts[seq.map_name]
        pose = seq.poses[f.frame]
        bev = seq.bev(f.frame)
        h, w = bev.shape[1:]
        ext = [-w / 2 * resolution, w / 2 * resolution, -h / 2 * resolution, h / 2 * resolution]
        gt = labellers[seq.map_name].labels(pose[:2], pose[2], (h, w), resolution) != 0
        grey = np.where(gt, 0.72, 1.0)
        row[0].imshow(grey, cmap="gray", vmin=0, vmax=1, extent=ext)
        _sd_lines(row[0], ctx.sd, pose)
        row[1].imshow(np.ones_like(grey), cmap="gray", vmin=0, vmax=1, extent=ext)
        _draw_model(row[1], f.prior, pose, "#7a7a7a")
        _sd_lines(row[1], ctx.sd, pose)
        row[2].imshow(np.nan_to_num(bev[0], nan=0.0), cmap="gray", extent=ext)
        if f.road_dt is not None:
            im = row[3].imshow(f.road_dt, cmap="RdBu_r", extent=ext, vmin=-10, vmax=10)
            fig.colorbar(im, ax=row[3], fraction=0.046)
        row[4].imshow(grey, cmap="gray", vmin=0, vmax=1, extent=ext)
        if f.posterior is not None:
            _draw_model(row[4], f.posterior, pose, "#2e9e44")
        else:
            row[4].text(0.5, 0.5, "no estimator row run", ha="center", va="center", transform=row[4].transAxes)
        for j, ax in enumerate(row):
            extra = f" ({ROW_NAMES.get(f.posterior_row, '')})" if j == 4 and f.posterior_row else ""
            ax.set_title(f"{titles[j]}{extra}", fontsize=9)
            ax.set_xlim(ext[0], ext[1])
            ax.set_ylim(ext[2], ext[3])
            ax.set_aspect("equal")
            ax.tick_params(labelsize=7)
        row[0].set_ylabel(f"{seq.name}\nframe {int(seq.frames[f.frame])}", fontsize=9)
    fig.suptitle("MapLite 2.0 on held-out maps (thesis Fig. 4-6 style): vehicle at the centre, forward up", fontsize=11)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
