"""Speed of the online structured HD map estimator (thesis 4.3.3 "Belief Update") on one CPU core.

The goal (ours): an estimator update per frame with the in-view parameters of one intersection at
256 x 256, 0.2 m in at most 100 ms (10 Hz). Measured, CPU time (time.process_time) and wall time,
medians, one thread (OMP_NUM_THREADS=1, cv2.setNumThreads(1)):

  drive_*          every frame of a drive through one intersection of the held-out real map
                   (DEU_Starnberg-1_1_T-1; its SD map derived with 8 m perturbation, seed 0; the
                   MapLite prior fitted on the two train maps), frames every 4 m, oracle distance
                   transforms from the GT label raster: the realistic sequential update
                   (posterior of frame t is the prior of frame t + 1);
  intersection_*   the drive's frame with the most ports in view, its update repeated ``--repeats``
                   times from the same belief (the worst case the goal names);
  crossroads_*     the synthetic 4-way crossroads (tests/hdmap) from a prior perturbed by up to 1 m,
                   vehicle at the centre: all 4 ports and ~40 knot parameters in view;
  drivable_sdt     the part of an update spent on the drivable-region transform the estimator
                   derives from the three class transforms (src.runtime.maplite2.hdmap.estimator.fields).

Reports the number of in-view parameters (knots, ports, corners) and the L-BFGS-B iterations / cost
evaluations. The models are per-corner (src.runtime.maplite2.hdmap.model, ours: one intersection-corner
shape per corner in Theta, what ``train.py model=maplite_prior`` now fits), so each update also
solves the in-view corners; ``--global-corners`` measures the global-k model (no corner parameter). Usage: python experiments/bench_hdmap_estimator.py [--repeats 15]
Writes experiments/results/bench_hdmap_estimator.json.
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

from src.maps.hd_loader import load_hd_map
from src.maps.hd_paths import intersection_traversal
from src.maps.hd_raster import LabelRasterizer
from src.maps.hd_to_sd import derive_sd_map
from src.runtime.maplite2.hdmap.estimator import CLASSES, HDMapEstimator
from src.runtime.maplite2.hdmap.estimator.fields import FieldGrid
from src.runtime.maplite2.hdmap.fit import fit_hd_map
from src.runtime.maplite2.hdmap.model import CORNER
from src.runtime.maplite2.hdmap.prior import fit_prior
from src.runtime.maplite2.distance_transforms import class_distance_transforms
from src.utils.paths import real_data_dir

REAL = real_data_dir() / "hd_maps"
TRAIN = {"lanelet2_karlsruhe_mapping_example": REAL / "lanelet2_karlsruhe_mapping_example.osm",
         "DEU_A9-3_1_T-1": REAL / "DEU_A9-3_1_T-1.xml"}
HELDOUT = REAL / "DEU_Starnberg-1_1_T-1.xml"
INTERSECTION = 1            # the Starnberg intersection of tests/hdmap/test_hdmap_estimator.py
SHAPE, RES = (256, 256), 0.2
GOAL_S = 0.100


def oracle_dts(rast: LabelRasterizer, pose) -> dict:
    lab = rast.labels(pose[:2], pose[2], SHAPE, RES)
    return dict(zip(CLASSES, class_distance_transforms(lab, np.ones(SHAPE, bool), resolution=RES, classes=(1, 2, 3))))


def drive_poses(hd, intersection_id: int, before_m=50.0, after_m=35.0, step_m=4.0) -> list[np.ndarray]:
    """Poses every ``step_m`` along a lane path through one intersection (as the estimator tests)."""
    return intersection_traversal(hd, intersection_id, before_m, after_m, step_m)[0]


def timed_update(est: HDMapEstimator, dts, pose):
    t, c = time.perf_counter(), time.process_time()
    rep = est.update(dts, RES, pose)
    return rep, time.perf_counter() - t, time.process_time() - c


def repeat_update(model, dts, pose, repeats: int) -> dict:
    """The same update from the same belief ``repeats`` times: medians and the report of the last."""
    wall, cpu = [], []
    for _ in range(repeats):
        rep, w, c = timed_update(HDMapEstimator(model), dts, pose)
        wall.append(w)
        cpu.append(c)
    return {"s": round(float(np.median(wall)), 5), "cpu_s": round(float(np.median(cpu)), 5),
            "vs_goal_100ms": round(float(np.median(cpu)) / GOAL_S, 3), **summary(rep)}


CORNERS = True              # per-corner models (module doc); --global-corners turns it off


def summary(rep) -> dict:
    return {"ok": rep.ok, "n_in_view": rep.n_in_view, "n_knots": rep.n_knots, "n_ports": rep.n_ports,
            "n_corners": rep.n_corners,
            "iterations": rep.iterations, "evaluations": rep.evaluations,
            "delta_before_m": round(rep.delta_before, 4), "delta_after_m": round(rep.delta_after, 4)}


def crossroads_case(repeats: int) -> dict:
    from tests.helpers.hd_maps import crossroads_map, exact_crossroads_sd   # the known-answer maps of the tests

    hd = crossroads_map()
    fit = fit_hd_map(hd, exact_crossroads_sd(), iou_resolution_m=0, corners=CORNERS)
    m = fit.model
    rng = np.random.default_rng(0)
    scale = np.where(m.ptype == 4, 0.1, np.where(m.ptype == CORNER, 0.25, 1.0))
    var = np.where(m.ptype == 4, 0.05, np.where(m.ptype == CORNER, 0.4, 1.0))
    mean = fit.theta + rng.uniform(-1, 1, m.n_params) * scale
    corner = m.ptype == CORNER
    mean[corner] = np.maximum(mean[corner], 0.0)
    prior = m.copy_values(mean, var)
    pose = np.array([0.0, -1.75, 0.0])
    return repeat_update(prior, oracle_dts(LabelRasterizer(hd), pose), pose, repeats)


def heldout_prior_and_maps():
    """The MapLite prior fitted on the train maps (SD error 8 m, seed 0), the held-out HD map and its SD map."""
    fits = []
    for name, path in TRAIN.items():
        hd = load_hd_map(path)
        fits.append(fit_hd_map(hd, derive_sd_map(hd, 8.0, seed=0), iou_resolution_m=0, name=name, corners=CORNERS))
    prior = fit_prior(fits, {"train": sorted(TRAIN)})
    hd = load_hd_map(HELDOUT)
    return prior, hd, derive_sd_map(hd, 8.0, seed=0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--out", default=str(ROOT / "experiments" / "results" / "bench_hdmap_estimator.json"))
    parser.add_argument("--global-corners", action="store_true", help="the global-k model (no corner parameters)")
    args = parser.parse_args()
    global CORNERS
    CORNERS = not args.global_corners
    cv2.setNumThreads(1)
    load_start = list(os.getloadavg())

    prior, hd, sd = heldout_prior_and_maps()
    model, _ = prior.model_for(sd)
    rast = LabelRasterizer(hd)
    poses = drive_poses(hd, INTERSECTION)
    frames = [oracle_dts(rast, p) for p in poses]

    est = HDMapEstimator(model)
    rows, beliefs = [], []
    for dts, pose in zip(frames, poses):
        beliefs.append(est.model.copy_values(est.model.mean, est.model.var))
        rep, w, c = timed_update(est, dts, pose)
        rows.append((rep, w, c))
    cpu = np.array([c for _, _, c in rows])
    wall = np.array([w for _, w, _ in rows])
    k = int(np.argmax([r.n_ports * 1000 + r.n_in_view for r, _, _ in rows]))

    grid_cpu = []
    for _ in range(args.repeats):
        c = time.process_time()
        FieldGrid(frames[k], RES, poses[k], 10.0, 1.0)
        grid_cpu.append(time.process_time() - c)

    result = {
        "grid": list(SHAPE), "resolution_m": RES, "threads": 1, "corner_params": CORNERS,
        "drive": {"map": HELDOUT.stem, "intersection": INTERSECTION, "frames": len(rows),
                  "all_ok": all(r.ok for r, _, _ in rows),
                  "median_s": round(float(np.median(wall)), 5), "median_cpu_s": round(float(np.median(cpu)), 5),
                  "p90_cpu_s": round(float(np.percentile(cpu, 90)), 5), "max_cpu_s": round(float(cpu.max()), 5),
                  "median_vs_goal_100ms": round(float(np.median(cpu)) / GOAL_S, 3),
                  "frames_over_goal": int((cpu > GOAL_S).sum()),
                  "median_n_in_view": float(np.median([r.n_in_view for r, _, _ in rows])),
                  "median_iterations": float(np.median([r.iterations for r, _, _ in rows])),
                  "max_ports_in_view": int(max(r.n_ports for r, _, _ in rows)),
                  "median_corners_in_view": float(np.median([r.n_corners for r, _, _ in rows]))},
        "intersection": {"frame": k, **repeat_update(beliefs[k], frames[k], poses[k], args.repeats)},
        "crossroads": crossroads_case(args.repeats),
        "drivable_sdt_cpu_s": round(float(np.median(grid_cpu)), 5),
        "repeats": args.repeats, "machine": platform.platform(), "cpu_count": os.cpu_count(),
        "load_average_start": load_start, "load_average": list(os.getloadavg()),
    }
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
