"""Speed of the MapLite 2.0 perception front end on one CPU core (thesis 4.3.2; medians, ratios:
ARCHITECTURE.md, Tests and experiments).

Measures, in one process on one thread:
  paint_scan        ``paint_points`` of one 130k-point scan into 6 surround cameras of 1936 x 1216
                    (the thesis's camera size, 4.4.1): the once-per-scan painting cost;
  add_scan          ``BevAccumulator.add`` of one scan with its colours given (sort + colour bins);
  project           ``BevAccumulator.project`` of 40 stored scans x 130k points (5.2 M points, 4 s at
                    10 Hz, thesis 4.4.1) into the (0.2, 0.4, 0.8) m grid of 51.2 m: the per-frame cost;
  project_no_colour the same without colour;
  project_bev       the functional form on the same 40 clouds (no slice culling, colour binned per call);
  dt_cv2 / dt_scipy the occlusion-aware SDTs of the 3 thesis classes at 512 x 512 with either exact EDT;
and the ratios to the goals (project <= 100 ms, 3-class DT <= 20 ms) and to a machine-speed reference
measured in the same run (one np.bincount over 5.2 M random keys).

Scans: an HDL-64-like pattern (64 lasers from -24.8 to +2 deg, 2048 azimuths) over a ground plane
1.73 m below the sensor, rays that would reach the ground beyond 60 m ending on walls between 20 and
60 m, 3 cm noise; the car drives at 10 m/s with a 0.1 rad/s yaw rate, so old scans lie behind it.

Usage: python experiments/bench_bev_projection.py [--repeats 15]
Writes experiments/results/bench_bev_projection.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
os.environ.setdefault("OMP_NUM_THREADS", "1")

import cv2
import numpy as np

from src.runtime.maplite2.distance_transforms import class_distance_transforms
from src.runtime.maplite2.bev.projection import (
    BevAccumulator,
    BevGridSpec,
    CameraModel,
    paint_points,
    pose_matrix,
    project_bev,
)
from src.utils.paths import display_path, real_data_dir
from src.utils.timing import median_time

GOAL_PROJECT_S = 0.100
GOAL_DT_S = 0.020
N_SCANS, RATE_HZ, SPEED, YAW_RATE = 40, 10.0, 10.0, 0.1


def lidar_scan(rng, n_columns: int = 2048) -> tuple[np.ndarray, np.ndarray]:
    elev = np.deg2rad(np.linspace(-24.8, 2.0, 64))
    az = np.linspace(-np.pi, np.pi, n_columns, endpoint=False)
    e, a = np.meshgrid(elev, az, indexing="ij")
    ground = np.where(e < 0, 1.73 / np.tan(np.maximum(-e, 1e-6)), np.inf)
    wall = rng.uniform(20, 60, e.shape)
    r = np.where(ground < 60, ground, wall) + rng.normal(0, 0.03, e.shape)
    pts = np.stack([r * np.cos(e) * np.cos(a), r * np.cos(e) * np.sin(a), r * np.sin(e)], -1).reshape(-1, 3)
    return pts.astype(np.float32), rng.uniform(0, 1, len(pts)).astype(np.float32)


def surround_cameras(rng) -> list:
    width, height, f = 1936, 1216, 1000.0
    base = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    out = []
    for k in range(6):
        yaw = k * np.pi / 3
        t = np.eye(4)
        c, s = np.cos(yaw), np.sin(yaw)
        t[:3, :3] = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ base
        t[:3, 3] = (1.5 * c, 0.8 * s, 0.3)
        cam = CameraModel(np.array([[f, 0, width / 2], [0, f, height / 2], [0, 0, 1]]), t, width, height, name=f"cam{k}")
        out.append((rng.integers(0, 256, (height, width, 3), dtype=np.uint8), cam))
    return out


def drive_poses(n: int) -> list[np.ndarray]:
    poses, x, y, yaw = [], 0.0, 0.0, 0.0
    for _ in range(n):
        poses.append(pose_matrix((x, y, yaw)))
        x += SPEED / RATE_HZ * np.cos(yaw)
        y += SPEED / RATE_HZ * np.sin(yaw)
        yaw += YAW_RATE / RATE_HZ
    return poses


def bev_labels(rng, n: int = 512, res: float = 0.1):
    """A BEV label image with a road crossing (intersection), lane lines, and missing data beyond
    range and behind two occluders, as a segmenter would give it."""
    yy, xx = np.mgrid[0:n, 0:n] * res - n * res / 2
    labels = np.zeros((n, n), np.int64)
    road = (np.abs(yy + 0.05 * xx) < 5) | (np.abs(xx - 3) < 4)
    labels[road] = 1
    labels[(np.abs(yy + 0.05 * xx) < 5) & (np.abs(xx - 3) < 4)] = 2
    labels[road & (np.abs(np.abs(yy + 0.05 * xx) - 1.75) < 0.08)] = 3
    valid = np.hypot(xx, yy) < 24
    for cx, cy in ((8.0, 2.0), (-6.0, -3.0)):
        ang = np.arctan2(yy - 0, xx - 0) - np.arctan2(cy, cx)
        behind = (np.abs((ang + np.pi) % (2 * np.pi) - np.pi) < 0.12) & (np.hypot(xx, yy) > np.hypot(cx, cy))
        valid &= ~behind
    valid &= rng.random((n, n)) > 0.02
    return labels, valid


def real_fixture() -> dict:
    """Quality numbers on the real SemanticKITTI scan (the real data folder): the multi-resolution rule's coverage
    and the edges the naive SDT puts along lidar gaps versus the occlusion-aware one."""
    from scipy import ndimage

    from src.runtime.maplite2.distance_transforms import signed_distance_transform

    path = real_data_dir() / "lidar_semantickitti" / "000000.bin"
    if not path.is_file():
        return {"skipped": f"{display_path(path)} not present"}
    scan = np.fromfile(path, dtype=np.float32).reshape(-1, 4)
    label = np.fromfile(path.with_suffix(".label"), dtype=np.uint32) & 0xFFFF
    fine = BevGridSpec(resolutions=(0.2,))
    single = project_bev([(scan[:, :3], scan[:, 3], np.eye(4))], spec=fine)
    multi = project_bev([(scan[:, :3], scan[:, 3], np.eye(4))], spec=BevGridSpec())
    on_road = np.isin(label, (40, 44))
    road = project_bev([(scan[on_road, :3], scan[on_road, 3], np.eye(4))], spec=fine).count > 0
    valid = single.count > 0
    sdt = signed_distance_transform(road, valid, 0.2, 10.0)
    naive = (ndimage.distance_transform_edt(road) - ndimage.distance_transform_edt(~road)) * 0.2
    edges = lambda d: int(((np.abs(d) <= 0.2 + 1e-6) & road).sum())
    return {"scan": str(path.name), "valid_fraction_0.2m_only": round(single.valid_fraction, 4),
            "valid_fraction_multires": round(multi.valid_fraction, 4),
            "road_edge_cells_occlusion_aware": edges(sdt), "road_edge_cells_naive": edges(naive),
            "median_road_sdt_m_occlusion_aware": float(np.median(sdt[road])),
            "median_road_sdt_m_naive": float(np.median(naive[road]))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--out", default=str(ROOT / "experiments" / "results" / "bench_bev_projection.json"))
    args = parser.parse_args()
    cv2.setNumThreads(1)
    load_start = list(os.getloadavg())
    rng = np.random.default_rng(0)
    cams = surround_cameras(rng)
    scans = [lidar_scan(rng) for _ in range(N_SCANS)]
    poses = drive_poses(N_SCANS)
    spec = BevGridSpec()

    rgb0 = paint_points(scans[0][0], cams)
    paint_s, paint_cpu = median_time(lambda: paint_points(scans[0][0], cams), max(3, args.repeats // 3))
    colours = [paint_points(p, cams) for p, _ in scans]
    seen_fraction = float(np.isfinite(rgb0[:, 0]).mean())

    acc = BevAccumulator(spec, n_scans=N_SCANS)
    for (p, i), t, c in zip(scans, poses, colours):
        acc.add(p, i, t, rgb=c)
    spare = BevAccumulator(spec, n_scans=N_SCANS)
    add_s, add_cpu = median_time(lambda: spare.add(scans[0][0], scans[0][1], poses[0], rgb=colours[0]), args.repeats)

    now = poses[-1]
    frame = acc.project(now)
    project_s, project_cpu = median_time(lambda: acc.project(now), args.repeats)

    bare = BevAccumulator(spec, n_scans=N_SCANS)
    for (p, i), t in zip(scans, poses):
        bare.add(p, i, t)
    nocol_s, nocol_cpu = median_time(lambda: bare.project(now), args.repeats)

    inv_now = np.linalg.inv(now)
    clouds = [(p, i, inv_now @ t) for (p, i), t in zip(scans, poses)]
    func_s, func_cpu = median_time(lambda: project_bev(clouds, colours, spec), max(3, args.repeats // 3))

    # a machine-speed reference in the same run: one plain np.bincount of 5.2 M random cell keys (the
    # cheapest single statistic over all points); the ratio travels between loaded and quiet machines
    total_points = sum(len(p) for p, _ in scans)
    ref_keys = np.random.default_rng(1).integers(0, 258 * 258, total_points)
    ref_s, ref_cpu = median_time(lambda: np.bincount(ref_keys, minlength=258 * 258), args.repeats)

    labels, valid = bev_labels(rng)
    dt_cv2 = median_time(lambda: class_distance_transforms(labels, valid, 4, 0.1, 10.0, classes=(1, 2, 3)), args.repeats)
    dt_scipy = median_time(lambda: class_distance_transforms(labels, valid, 4, 0.1, 10.0, classes=(1, 2, 3),
                                                              backend="scipy"), max(3, args.repeats // 3))
    dt_cv2_4 = median_time(lambda: class_distance_transforms(labels, valid, 4, 0.1, 10.0), args.repeats)

    result = {
        "scans": N_SCANS, "points_per_scan": len(scans[0][0]), "total_points": total_points,
        "points_read": frame.n_read, "points_in_grid": frame.n_points, "grid": list(spec.shape), "resolutions_m": list(spec.resolutions),
        "valid_fraction": round(frame.valid_fraction, 4), "camera_seen_fraction": round(seen_fraction, 4),
        "threads": 1,
        "paint_scan_s": round(paint_s, 5), "paint_scan_cpu_s": round(paint_cpu, 5),
        "add_scan_s": round(add_s, 5), "add_scan_cpu_s": round(add_cpu, 5),
        "project_s": round(project_s, 5), "project_cpu_s": round(project_cpu, 5),
        "project_no_colour_s": round(nocol_s, 5), "project_no_colour_cpu_s": round(nocol_cpu, 5),
        "project_bev_functional_s": round(func_s, 5), "project_bev_functional_cpu_s": round(func_cpu, 5),
        "project_vs_goal_100ms": round(project_cpu / GOAL_PROJECT_S, 2),
        "dt_3_classes_512_cv2_s": round(dt_cv2[0], 5), "dt_3_classes_512_cv2_cpu_s": round(dt_cv2[1], 5),
        "dt_3_classes_512_scipy_s": round(dt_scipy[0], 5), "dt_3_classes_512_scipy_cpu_s": round(dt_scipy[1], 5),
        "dt_4_classes_512_cv2_cpu_s": round(dt_cv2_4[1], 5),
        "dt_scipy_over_cv2": round(dt_scipy[1] / dt_cv2[1], 2),
        "dt_vs_goal_20ms": round(dt_cv2[1] / GOAL_DT_S, 2),
        "reference_bincount_5M_cpu_s": round(ref_cpu, 5),
        "project_over_reference_bincount": round(project_cpu / ref_cpu, 2),
        "project_no_colour_over_reference_bincount": round(nocol_cpu / ref_cpu, 2),
        "project_colour_over_no_colour": round(project_cpu / nocol_cpu, 2),
        "project_bev_functional_over_accumulator": round(func_cpu / project_cpu, 2),
        "real_semantickitti": real_fixture(),
        "repeats": args.repeats, "machine": platform.platform(), "cpu_count": os.cpu_count(),
        "load_average_start": load_start, "load_average": list(os.getloadavg()),
    }
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
