"""`python simulate.py world=bev`: the BEV segmentation dataset rendered from real HD maps (thesis 4.3.2, 4.4.1).

For every map of the split lists: build the scene (scene.py), plan drives through its
intersections (drive.py), and along each drive scan the four lidars and render the six cameras
every ``scan_period_s``; the real runtime projection (src.runtime.maplite2.bev.projection.BevAccumulator)
paints each scan once and grids the last ``accumulate_s`` of scans at every frame pose. Each frame
gets the SDT channel from the map's derived, OSM-like perturbed SD map (the car's own
src.runtime.maplite2.bev.sdt.sd_distance_channel, so the segmenter trains on exactly the channel
the car computes) and labels from the HD map (src.maps.hd_raster, one polygon per fill), 255 where
the BEV has no lidar data. Written through
src.data.bev.frames.BevDatasetWriter; a complete dataset made with the same generator settings is
not rewritten.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, fields, replace
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from src.data.bev.frames import (
    CHANNELS,
    CLASSES,
    IGNORE_INDEX,
    MANIFEST,
    BevDatasetWriter,
)
from src.maps.errors import MapFormatError
from src.maps.hd_loader import load_hd_map
from src.maps.hd_map import HDMap
from src.maps.hd_raster import LabelRasterizer
from src.maps.hd_to_sd import derive_sd_map
from src.runtime.maplite2.bev.projection import BevAccumulator, BevGridSpec, CameraModel
from src.runtime.maplite2.bev.sdt import sd_distance_channel
from src.sim.bev.cameras import CameraParams, CameraRig
from src.sim.bev.drive import DriveParams, frame_indices, plan_drives
from src.sim.bev.layout import assume_markings
from src.sim.bev.lidar import LidarParams, LidarRig
from src.sim.bev.scene import Region, Scene, SceneParams

GENERATOR_VERSION = 4   # bump when the rendering changes, so datasets made by older code are redone


@dataclass(frozen=True)
class FrameParams:
    grid_m: float = 51.2                    # ours: 256 x 256 cells at 0.2 m
    resolutions: tuple = (0.2, 0.4, 0.8)    # thesis 4.3.2 "several resolutions"; finest 0.2 m (ours)
    scan_period_s: float = 0.5              # ours: one revolution of all four lidars every 0.5 s (CPU-sized)
    accumulate_s: float = 4.0               # thesis 4.3.2 / 4.4.1: four seconds of data per frame
    frame_every_s: float = 1.5              # ours: thesis frames are at 10 Hz; 1.5 s keeps frames distinct
    near_intersection_m: float = 30.0       # ours: frames twice as dense within this of an intersection
    sdt_clip_m: float = 20.0                # ours: above the ~10 m SD error so the offset stays visible
    perturb_m: float = 8.0                  # thesis 4.3.1: OSM errors up to ~10 m
    region_margin_m: float = 45.0           # ours: ground rendered this far around a drive (>= half grid diagonal)
    assume_markings: bool = True            # ours: paint (and label) lines between lanes of maps that carry none


def _params(cls, values: dict | None):
    values = dict(values or {})
    unknown = set(values) - {f.name for f in fields(cls)}
    if unknown:
        raise ValueError(f"{cls.__name__}: unknown parameter(s) {sorted(unknown)}; expected some of "
                         f"{[f.name for f in fields(cls)]}")
    return replace(cls(), **{k: _tuples(v) for k, v in values.items()})


def _tuples(v):
    return tuple(_tuples(x) for x in v) if isinstance(v, (list, tuple)) else v


def load_map(path: str | Path, name: str = "") -> HDMap:
    """Lanelet2 or CommonRoad HD map (src.maps.hd_loader); any failure is a MapFormatError naming the file."""
    path = Path(path)
    try:
        return load_hd_map(path, name=name)
    except MapFormatError as e:
        msg = str(e)
        raise MapFormatError(msg if str(path) in msg else f"{path}: {msg}") from e
    except Exception as e:   # parser errors of the readers' libraries
        raise MapFormatError(f"{path}: cannot load HD map {name!r} ({type(e).__name__}: {e}); expected a "
                             "Lanelet2 .osm or CommonRoad .xml lane map") from e


@dataclass
class _Job:
    name: str
    source: str
    drives: int
    seed: int
    scene: SceneParams
    lidar: LidarParams
    cameras: CameraParams
    drive: DriveParams
    frame: FrameParams


def _sun(rng: np.random.Generator) -> np.ndarray:
    el, az = np.radians(rng.uniform(25, 65)), rng.uniform(0, 2 * np.pi)   # ours: daytime
    return np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])


class FrameMaker:
    """One map's sensors, projection, SDT and labels; ``scan`` adds a scan at a pose, ``frame`` grids."""

    def __init__(self, hd: HDMap, scene: Scene, job: _Job):
        fp = job.frame
        self.fp, self.scene = fp, scene
        self.sd = derive_sd_map(hd, perturb_m=fp.perturb_m, seed=job.seed)
        # a cell is lane_line when the paint touches it: its centre within half a line plus half a cell
        self.labeller = LabelRasterizer(hd, lane_line_width_m=job.scene.line_width_m + fp.resolutions[0])
        self.spec = BevGridSpec.square(fp.grid_m, fp.resolutions)
        self.lidar, self.cams = LidarRig(job.lidar, job.seed), CameraRig(job.cameras, job.seed)
        self.models = [CameraModel(c.K, c.T_vehicle_camera, c.width, c.height, name=f"cam{k}")
                       for k, c in enumerate(self.cams.cameras)]
        self.n_scans = max(round(fp.accumulate_s / fp.scan_period_s), 1)
        self.acc = BevAccumulator(self.spec, n_scans=self.n_scans)

    def reset(self) -> None:
        self.acc = BevAccumulator(self.spec, n_scans=self.n_scans)

    def scan(self, region: Region, T: np.ndarray, sun: np.ndarray, rng: np.random.Generator) -> None:
        scan = self.lidar.scan(self.scene, region, T, rng)
        images = [((img * 255 + 0.5).astype(np.uint8), m)
                  for (img, _), m in zip(self.cams.render(self.scene, region, T, sun, rng), self.models)]
        self.acc.add(scan.points, scan.intensity, T, images=images)

    def frame(self, T: np.ndarray, x: float, y: float, yaw: float) -> tuple[np.ndarray, np.ndarray]:
        """(6, H, W) float32 channels in manifest order and (H, W) uint8 labels at pose (x, y, yaw)."""
        spec = self.spec
        f = self.acc.project(T)
        ch = np.empty((len(CHANNELS),) + spec.shape, np.float32)
        ch[0:2] = f.channels[0:2]
        ch[2:5] = f.channels[2:5] / 255.0
        ch[5] = sd_distance_channel(self.sd, (x, y, yaw), spec, self.fp.sdt_clip_m)
        lab = self.labeller.labels(np.array([x, y]), yaw, spec.shape, spec.resolution)
        lab[np.isnan(ch[0]) & np.isnan(ch[1])] = IGNORE_INDEX
        return ch, lab


def render_map(job: _Job) -> dict:
    """All frames of one map: bev (n, 6, H, W) float16, labels (n, H, W) uint8, poses, counts."""
    t0 = time.time()
    fp = job.frame
    hd = load_map(job.source, job.name)
    if fp.assume_markings:
        hd = assume_markings(hd)
    scene = Scene(hd, job.scene, job.seed)
    maker = FrameMaker(hd, scene, job)
    drives = plan_drives(hd, job.drives, job.drive, fp.accumulate_s, job.seed)
    bev, labels, poses, scans = [], [], [], 0
    for k, drive in enumerate(drives):
        rng = np.random.default_rng([job.seed, 30, k])
        times, s_at, xy, yaw = drive.poses(job.drive, fp.scan_period_s)
        near = drive.near_intersection(s_at, fp.near_intersection_m)
        frames = set(frame_indices(times, near, fp.accumulate_s - fp.scan_period_s, fp.frame_every_s))
        if not frames:
            continue
        last = max(frames)
        region = scene.region(xy[:last + 1].min(0) - fp.region_margin_m, xy[:last + 1].max(0) + fp.region_margin_m)
        maker.reset()
        sun = _sun(rng)
        for i in range(last + 1):
            T = scene.ground_pose(xy[i, 0], xy[i, 1], yaw[i])
            maker.scan(region, T, sun, rng)
            scans += 1
            if i in frames:
                ch, lab = maker.frame(T, xy[i, 0], xy[i, 1], yaw[i])
                bev.append(ch.astype(np.float16))
                labels.append(lab)
                # drives of one map follow each other on one clock, 1000 s apart
                poses.append((float(times[i]) + 1000.0 * k, float(xy[i, 0]), float(xy[i, 1]), float(yaw[i])))
    h, w = maker.spec.shape
    return {"name": job.name, "bev": np.stack(bev) if bev else np.zeros((0, len(CHANNELS), h, w), np.float16),
            "labels": np.stack(labels) if labels else np.zeros((0, h, w), np.uint8), "poses": poses,
            "scans": scans, "drives": len(drives), "seconds": time.time() - t0}


def _stats(labels: np.ndarray, bev: np.ndarray) -> dict:
    valid = labels != IGNORE_INDEX
    counts = np.bincount(labels[valid].ravel(), minlength=len(CLASSES))[:len(CLASSES)]
    return {"valid_fraction": float(valid.mean()) if labels.size else 0.0,
            "class_shares": {c: float(n / max(counts.sum(), 1)) for c, n in zip(CLASSES, counts)},
            "counts": counts}


def generate(root: str, maps: dict, split: dict, sizes: dict, size: str = "default", seed: int = 0,
             overwrite: bool = False, workers: int = 1, progress: bool = True, scene: dict | None = None,
             lidar: dict | None = None, cameras: dict | None = None, drive: dict | None = None,
             frame: dict | None = None, extra_train: dict | None = None) -> dict:
    """Render and write the dataset; returns the summary simulate.py prints.

    ``maps``: {name: HD map path}; ``split``: {train|val|heldout: [names]}; ``sizes``: {preset:
    {drives: {split: drives per map}, frame: {...FrameParams overrides}}} (configs/world/bev.yaml is
    their only source), ``size`` picks one.
    ``extra_train``: {name: HD map path} added to the train split after every split map, so the
    split maps keep their seeds (and frames) (src.sim.bev.osm_hd_maps; None: none).
    """
    t0 = time.time()
    if size not in sizes:
        raise ValueError(f"world=bev: size {size!r}; expected one of {sorted(sizes)}")
    preset = sizes[size]
    frame_over = {**(frame or {}), **(preset.get("frame") or {})}
    params = {"scene": _params(SceneParams, scene), "lidar": _params(LidarParams, lidar),
              "cameras": _params(CameraParams, cameras), "drive": _params(DriveParams, drive),
              "frame": _params(FrameParams, frame_over)}
    assigned = {}
    for part, names in (split or {}).items():
        if part not in preset["drives"]:
            raise ValueError(f"world=bev: split {part!r}; expected train, val or heldout")
        for name in names or []:
            if name not in maps:
                raise ValueError(f"world=bev: split {part} names map {name!r}, which is not in maps {sorted(maps)}")
            if name in assigned:
                raise ValueError(f"world=bev: map {name!r} is in split {assigned[name]} and {part}")
            assigned[name] = part
    for name, path in (extra_train or {}).items():
        if name in maps or name in assigned:
            raise ValueError(f"world=bev: extra train map {name!r} clashes with a map of maps {sorted(maps)}")
        maps = {**maps, name: path}
        assigned[name] = "train"
    if not assigned:
        raise ValueError("world=bev: the split lists name no map")
    generator = json.loads(json.dumps({"world": "bev", "generator_version": GENERATOR_VERSION, "size": size,
                                       "seed": int(seed), "maps": {n: str(maps[n]) for n in assigned},
                                       "split": assigned, "drives": preset["drives"],
                                       **{k: asdict(v) for k, v in params.items()}}))
    root_p = Path(root)
    manifest_path = root_p / MANIFEST
    if not overwrite and manifest_path.is_file():
        old = json.loads(manifest_path.read_text())
        if old.get("generator") == generator:
            return {"root": str(root_p), "status": "complete, not rewritten",
                    "frames": {n: m["frames"] for n, m in old["maps"].items()}}
    fp = params["frame"]
    spec = BevGridSpec.square(fp.grid_m, fp.resolutions)
    jobs = [_Job(n, str(maps[n]), int(preset["drives"][part]), int(seed) * 1000 + i, **params)
            for i, (n, part) in enumerate(assigned.items())]
    for j in jobs:   # fail early, naming the file, before hours of rendering
        load_map(j.source, j.name)
    summary = {"root": str(root_p), "frames": {}, "scans": 0, "class_shares": {}, "valid_fraction": {}}
    counts = np.zeros(len(CLASSES))
    valid_cells = total_cells = 0
    writer = BevDatasetWriter(root_p, spec.shape, spec.resolution, fp.sdt_clip_m, generator, overwrite=True)
    with writer:
        if workers > 1:
            pool = get_context("spawn").Pool(workers)
            results = pool.imap(render_map, jobs)
        else:
            pool, results = None, map(render_map, jobs)
        try:
            for job, res in zip(jobs, results):
                writer.write_map(job.name, res["bev"], res["labels"], res["poses"], job.source, assigned[job.name])
                st = _stats(res["labels"], res["bev"])
                counts += st["counts"]
                valid_cells += int((res["labels"] != IGNORE_INDEX).sum())
                total_cells += res["labels"].size
                summary["frames"][job.name] = len(res["poses"])
                summary["scans"] += res["scans"]
                summary["valid_fraction"][job.name] = round(st["valid_fraction"], 3)
                if progress:
                    print(f"  bev world: {job.name} ({assigned[job.name]}): {len(res['poses'])} frames, "
                          f"{res['drives']} drives, {res['seconds']:.0f} s", flush=True)
        finally:
            if pool is not None:
                pool.close()
                pool.join()
    summary["class_shares"] = {c: round(float(n / max(counts.sum(), 1)), 4) for c, n in zip(CLASSES, counts)}
    summary["valid_fraction"]["all"] = round(valid_cells / max(total_cells, 1), 3)
    summary["megabytes"] = round(sum(f.stat().st_size for f in root_p.rglob("*") if f.is_file()) / 1e6, 1)
    summary["seconds"] = round(time.time() - t0, 1)
    return summary
