"""Speed of the car-side MapLite 2.0 pipeline per frame on one CPU core (thesis 4.3, Fig. 4-2).

One drive through intersection 1 of the held-out real map DEU_Starnberg-1_1_T-1 (its SD map derived
with 8 m perturbation, seed 0; the MapLite prior fitted on the two train maps, as
experiments/bench_hdmap_estimator.py), on the thesis grid (51.2 m, (0.2, 0.4, 0.8) m, 256 x 256):
scans at 10 Hz at 8 m/s, each an HDL-64-like 130k-point pattern (experiments/bench_bev_projection.py)
with colours for the 3/4 of the points ahead and beside (what surround cameras see), 40 scans (4 s)
per frame, a frame every second scan once the window is full. Labels: the ground-truth raster at the
pose, 255 where the BEV has no lidar data (the Oracle row), so the numbers exclude the segmenter.

Per frame, CPU (time.process_time) and wall medians, one thread (OMP_NUM_THREADS=1, cv2 1 thread):
  projection   BevAccumulator.project of the 40 stored scans (5.2 M points);
  sdt          the SDT channel from the SD map at the pose;
  dts          the class distance transforms (road, intersection, lane line);
  estimator    the belief update (sequential: frame t's posterior is frame t + 1's prior);
  pipeline     the whole step minus the oracle's label rasterisation (= without the segmenter);
and our goals: estimator <= 100 ms, the whole pipeline against 10 Hz (100 ms). add_scan (once
per scan, not per frame) is reported beside. With ``--segmenter PATH`` (default: the BEV benchmark's
exported model when present) the ONNX segmenter is timed on the same frames too.

Usage: python experiments/bench_maplite2_pipeline.py [--every 2] [--segmenter PATH]
Writes experiments/results/bench_maplite2_pipeline.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
os.environ.setdefault("OMP_NUM_THREADS", "1")

import cv2
import numpy as np

from experiments.bench_bev_projection import lidar_scan
from experiments.bench_hdmap_estimator import (
    HELDOUT,
    INTERSECTION,
    drive_poses,
    heldout_prior_and_maps,
)
from src.maps.hd_raster import LabelRasterizer
from src.runtime.maplite2.pipeline import MapLite2Pipeline, PipelineParams

GOAL_S = 0.100                 # ours: estimator <= 100 ms; the pipeline against 10 Hz
RATE_HZ, SPEED = 10.0, 8.0
SEGMENTER = ROOT / "logs" / "train" / "runs" / "hdmap_benchmark" / "bev_deeplab.onnx"
STAGES = ("projection", "sdt", "dts", "estimator", "pipeline")


def scans(n: int, seed: int = 0):
    """``n`` scans: (points, intensity, rgb) with the back quarter of the points unseen (NaN colour)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        pts, inten = lidar_scan(rng)
        grey = 255.0 * inten
        rgb = np.stack([grey, grey, grey], axis=1).astype(np.float32)
        rgb[(pts[:, 0] < 0) & (np.abs(pts[:, 1]) < -pts[:, 0])] = np.nan     # behind: a 90 degree blind sector
        out.append((pts, inten, rgb))
    return out


def stats(values) -> dict:
    v = np.asarray(values, float)
    return {"median": round(float(np.median(v)), 5), "p90": round(float(np.percentile(v, 90)), 5),
            "max": round(float(v.max()), 5)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--every", type=int, default=2, help="a frame every this many scans")
    parser.add_argument("--segmenter", default=str(SEGMENTER) if SEGMENTER.is_file() else "")
    parser.add_argument("--out", default=str(ROOT / "experiments" / "results" / "bench_maplite2_pipeline.json"))
    args = parser.parse_args()
    cv2.setNumThreads(1)
    load_start = list(os.getloadavg())

    prior, hd, sd = heldout_prior_and_maps()
    rast = LabelRasterizer(hd)
    params = PipelineParams()
    n_window = params.max_scans
    poses = drive_poses(hd, INTERSECTION, before_m=50.0 + n_window * SPEED / RATE_HZ, after_m=35.0,
                        step_m=SPEED / RATE_HZ)
    pool = scans(8)     # 8 distinct point patterns, reused: the timing does not depend on which

    oracle_cpu = []

    def oracle(pose, spec):
        c = time.process_time()
        lab = rast.labels(np.array(pose[:2]), pose[2], spec.shape, spec.resolution)
        oracle_cpu.append(time.process_time() - c)
        return lab

    pipe = MapLite2Pipeline(sd, prior, None, params, oracle=oracle, keep_frames=bool(args.segmenter))
    add_cpu, rows, bevs = [], [], []
    for i, pose in enumerate(poses):
        t = i / RATE_HZ
        pts, inten, rgb = pool[i % len(pool)]
        c = time.process_time()
        pipe.add_scan(pts, inten, pose, t, rgb=rgb)
        add_cpu.append(time.process_time() - c)
        if i + 1 >= n_window and (i + 1 - n_window) % args.every == 0:
            n_oracle = len(oracle_cpu)
            r = pipe.step(pose, t)
            seg_cpu = oracle_cpu[-1] if len(oracle_cpu) > n_oracle else 0.0
            rows.append((r, seg_cpu))
            if args.segmenter and len(bevs) < 10:
                bevs.append(r.frame["bev"])
            r.frame = None

    res = [r for r, _ in rows]
    cpu = {k: [r.cpu_s.get(k, 0.0) for r in res] for k in ("projection", "sdt", "dts", "estimator")}
    wall = {k: [r.timings_s.get(k, 0.0) for r in res] for k in ("projection", "sdt", "dts", "estimator")}
    # the pipeline without the segmenter: the step minus its label stage (here the oracle's rasterisation)
    cpu["pipeline"] = [r.cpu_s["total"] - r.cpu_s.get("segmenter", 0.0) for r in res]
    wall["pipeline"] = [r.timings_s["total"] - r.timings_s.get("segmenter", 0.0) for r in res]
    statuses = {s: sum(r.status == s for r in res) for s in sorted({r.status for r in res})}
    pipe_cpu = float(np.median(cpu["pipeline"]))
    est_cpu = float(np.median(cpu["estimator"]))
    result = {
        "map": HELDOUT.stem, "intersection": INTERSECTION, "grid": list(pipe.spec.shape),
        "resolutions_m": list(params.resolutions), "scans_per_frame": n_window, "points_per_scan": len(pool[0][0]),
        "scan_rate_hz": RATE_HZ, "speed_mps": SPEED, "frame_every_scans": args.every, "frames": len(res),
        "threads": 1, "statuses": statuses,
        "median_n_in_view": float(np.median([r.report.n_in_view for r in res if r.report is not None])),
        "max_ports_in_view": int(max(r.report.n_ports for r in res if r.report is not None)),
        "cpu_s": {k: stats(v) for k, v in cpu.items()},
        "wall_s": {k: stats(v) for k, v in wall.items()},
        "add_scan_cpu_s": stats(add_cpu),
        "oracle_labels_cpu_s": stats([s for _, s in rows]),
        "estimator_vs_goal_100ms": round(est_cpu / GOAL_S, 3),
        "pipeline_vs_10hz": round(pipe_cpu / GOAL_S, 3),
        "pipeline_frames_over_100ms": int((np.asarray(cpu["pipeline"]) > GOAL_S).sum()),
        "pipeline_plus_add_scan_per_frame_cpu_s": round(pipe_cpu + args.every * float(np.median(add_cpu)), 5),
    }
    if args.segmenter:
        from src.runtime.maplite2.segmentation.segmenter import BevSegmenter

        seg = BevSegmenter(args.segmenter, threads=1)
        seg_cpu, seg_ok = [], 0
        for b in bevs:
            c = time.process_time()
            out = seg(b)
            seg_cpu.append(time.process_time() - c)
            seg_ok += bool(out.ok)
        result["segmenter"] = {"model": str(Path(args.segmenter).relative_to(ROOT)) if Path(args.segmenter)
                               .resolve().is_relative_to(ROOT) else args.segmenter,
                               "frames": len(bevs), "ok": seg_ok, "cpu_s": stats(seg_cpu),
                               "pipeline_with_segmenter_vs_10hz": round((pipe_cpu + float(np.median(seg_cpu)))
                                                                        / GOAL_S, 3)}
    result.update({"machine": platform.platform(), "cpu_count": os.cpu_count(),
                   "load_average_start": load_start, "load_average": list(os.getloadavg())})
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
