"""`python simulate.py world=lidar`: the synthetic lidar road-segmentation dataset (thesis 3.3.2, 3.4.2).

Writes, under ``root``::

    scans/NNNNNN.pcd     organised 64 x 2048 binary PCD (src.data.lidar.pcd)
    labels/NNNNNN.label  SemanticKITTI uint32 labels, one per point
    split.csv            scan,split,kind  (split: train | val | test; kind: rural | rural_marked | suburban)
    manifest.json        parameters and counts; a complete dataset with the same parameters is not rewritten

Every scan is its own random scene seen by one physical sensor unit (one draw of per-laser
errors for the dataset, as with a real car). Scans are independent, so ``workers`` processes
render disjoint scans; each file is written atomically.
"""

from __future__ import annotations

import csv
import json
from dataclasses import asdict
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from src.data.lidar.labels import write_label_file
from src.data.lidar.pcd import write_scan_pcd
from src.sim.lidar.scan import render_scan
from src.sim.lidar.scene import SCENE_KINDS, SceneParams, draw_scene
from src.sim.lidar.sensor import SensorParams, draw_lasers
from src.utils.atomic import atomic_open, atomic_write_text
from src.utils.config import from_mapping

SPLITS = ("train", "val", "test")


def _render_one(job):
    root, index, kind, seed, scene_p, sensor_p = job
    lasers = draw_lasers(sensor_p, np.random.default_rng([seed, 0]))
    rng = np.random.default_rng([seed, 1, index])
    scene = draw_scene(scene_p, rng, kind)
    scan = render_scan(scene, sensor_p, lasers, rng)
    name = f"{index:06d}"
    write_scan_pcd(Path(root) / "scans" / f"{name}.pcd", scan.xyz, scan.intensity, scan.ring, scan.returned,
                   scan.width, scan.height)
    write_label_file(Path(root) / "labels" / f"{name}.label", scan.semantic)
    return index, int(scan.returned.sum())


def generate_dataset(root: str, n_train: int = 40, n_val: int = 10, n_test: int = 50, seed: int = 0, workers: int = 2,
                     overwrite: bool = False, scene: dict | None = None, sensor: dict | None = None,
                     progress: bool = True) -> dict:
    """Render and write the dataset; returns a summary dict (what simulate.py prints)."""
    root_p = Path(root)
    scene_p = from_mapping(SceneParams, scene, "configs/world/lidar.yaml: scene")
    sensor_p = from_mapping(SensorParams, sensor, "configs/world/lidar.yaml: sensor")
    counts = {"train": int(n_train), "val": int(n_val), "test": int(n_test)}
    manifest = {"world": "lidar", "seed": int(seed), "counts": counts, "scene": asdict(scene_p),
                "sensor": asdict(sensor_p)}
    manifest_path = root_p / "manifest.json"
    if not overwrite and manifest_path.is_file():
        old = json.loads(manifest_path.read_text())
        if json.loads(json.dumps(manifest)) == {k: old.get(k) for k in manifest}:
            return {"root": str(root_p), "scans": sum(counts.values()), "status": "complete, not rewritten"}
    (root_p / "scans").mkdir(parents=True, exist_ok=True)
    (root_p / "labels").mkdir(parents=True, exist_ok=True)
    manifest_path.unlink(missing_ok=True)

    rows, jobs, index = [], [], 0
    kind_rng = np.random.default_rng([seed, 2])
    for split in SPLITS:
        for _ in range(counts[split]):
            kind = SCENE_KINDS[index % len(SCENE_KINDS)] if split == "test" else SCENE_KINDS[kind_rng.integers(3)]
            rows.append((f"{index:06d}", split, kind))
            jobs.append((str(root_p), index, kind, int(seed), scene_p, sensor_p))
            index += 1
    points = 0
    if workers > 1:
        with get_context("spawn").Pool(workers) as pool:
            for done, (_, n) in enumerate(pool.imap_unordered(_render_one, jobs), 1):
                points += n
                if progress and done % 10 == 0:
                    print(f"  lidar world: {done}/{len(jobs)} scans", flush=True)
    else:
        for job in jobs:
            points += _render_one(job)[1]
    with atomic_open(root_p / "split.csv", "w", newline="") as fp:
        writer = csv.writer(fp)
        writer.writerow(("scan", "split", "kind"))
        writer.writerows(rows)
    atomic_write_text(manifest_path, json.dumps(manifest, indent=2))  # last: the completion marker
    return {"root": str(root_p), "scans": len(rows), **{f"{k}_scans": v for k, v in counts.items()},
            "mean_returned_points": round(points / max(len(rows), 1))}
