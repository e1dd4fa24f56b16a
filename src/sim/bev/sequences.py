"""Evaluation sequences of the BEV world: one intersection traversal each (thesis 4.4.1, Table 4.2).

The thesis's sequences begin ten seconds before an intersection entrance and end five seconds
after its exit. The BEV world (src.sim.bev.world, src.sim.bev.drive) plans exactly such drives
and writes all drives of a map one after another on one clock, drive k at ``timestamp + 1000 k``;
so a map's frames split into drives at the timestamp jumps (``split_drives``), one sequence each.

For each map this module rebuilds what the generator used (``MapContext``):
- the HD map as the world rendered it (``assume_markings`` applied when the generator did), used
  for the ground truth of the evaluation;
- the SD prior ``derive_sd_map(hd, perturb_m, seed=job seed)`` with the job seed the generator
  gave the map (``seed * 1000 + its index in the manifest's split table``), so the prior, the
  stored SDT channel and the evaluation share one SD map (tests/hdmap check the SDT matches);
- the drives (``plan_drives`` with the same seed), for the densely sampled driven path; a drive
  whose re-planned scan poses do not reproduce the stored frame poses falls back to the frame
  poses (``Sequence.path_source`` says which).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from src.data.bev.frames import BevDataset, BevMap, read_bev_dataset
from src.maps.hd_map import HDMap
from src.maps.hd_to_sd import derive_sd_map, sd_error_field
from src.maps.sd_map import SDMap

DRIVE_CLOCK_S = 1000.0     # src.sim.bev.world: drive k of a map is written at timestamp + 1000 k
POSE_MATCH_M = 1e-3        # re-planned scan poses within this of the stored frame poses = same drive
PATH_STEP_S = 0.05         # ours: time step of the dense driven path (about 0.25-0.75 m)


@dataclass
class Sequence:
    """One intersection traversal: frames [start, stop) of a map."""

    map_name: str
    split: str
    drive: int
    frames: np.ndarray                 # (n,) frame indices into the map's arrays
    poses: np.ndarray                  # (n, 3) x, y, yaw in the map's local frame
    timestamps: np.ndarray             # (n,)
    path: np.ndarray                   # (K, 2) driven path from the first to the last frame pose
    path_source: str                   # "drive_plan" (dense, re-planned) | "frame_poses"
    bev_map: BevMap = field(repr=False)

    @property
    def name(self) -> str:
        return f"{self.map_name}/drive{self.drive}"

    def __len__(self) -> int:
        return len(self.frames)

    def bev(self, i: int) -> np.ndarray:
        """(6, H, W) float32 channels of the sequence's i-th frame."""
        return np.asarray(self.bev_map.bev[self.frames[i]], np.float32)

    def labels(self, i: int) -> np.ndarray:
        """(H, W) uint8 ground-truth labels (255 = no data) of the i-th frame."""
        return np.asarray(self.bev_map.labels[self.frames[i]])


@dataclass
class MapContext:
    """What the generator used for one map: its HD map, SD prior, job seed and drive plan."""

    name: str
    split: str
    seed: int
    hd: HDMap
    sd: SDMap
    generator: dict = field(repr=False)

    def drives(self):
        from src.sim.bev.drive import plan_drives
        from src.sim.bev.world import DriveParams, _params

        g = self.generator
        n = int(g["drives"][self.split])
        return plan_drives(self.hd, n, _params(DriveParams, g.get("drive")), float(g["frame"]["accumulate_s"]),
                           self.seed)

    def sd_error_field(self):
        """The displacement field that made ``sd`` from ``hd`` (src.maps.hd_to_sd.sd_error_field), or
        None for a context that does not record the world's SD error (``generator.frame.perturb_m``).
        Computed from ``hd``, the seed and the generator, so a context whose ``sd`` was replaced
        (dataclasses.replace) no longer matches it."""
        frame = (self.generator or {}).get("frame") or {}
        if "perturb_m" not in frame:
            return None
        return sd_error_field(self.hd, perturb_m=float(frame["perturb_m"]), seed=self.seed)


def _generator(dataset: BevDataset) -> dict:
    g = dataset.manifest.get("generator") or {}
    where = f"{dataset.root / 'manifest.json'}"
    for key in ("seed", "maps", "split", "frame", "drives"):
        if key not in g:
            raise ValueError(f"{where}: field 'generator.{key}' missing; expected a dataset written by "
                             "`python simulate.py world=bev` (src.sim.bev.world)")
    for key in ("perturb_m", "accumulate_s", "scan_period_s"):
        if key not in g["frame"]:
            raise ValueError(f"{where}: field 'generator.frame.{key}' missing; expected the world's FrameParams")
    return g


def map_context(dataset: BevDataset, name: str) -> MapContext:
    """Rebuild the HD map and SD prior the generator used for map ``name`` (module doc)."""
    from src.sim.bev.layout import assume_markings
    from src.sim.bev.world import load_map

    g = _generator(dataset)
    order = list(g["split"])
    if name not in order:
        raise ValueError(f"{dataset.root / 'manifest.json'}: map {name!r} not in generator.split {order}")
    seed = int(g["seed"]) * 1000 + order.index(name)   # src.sim.bev.world.generate: the job seed
    hd = load_map(g["maps"][name], name)
    if g["frame"].get("assume_markings", True):
        hd = assume_markings(hd)
    sd = derive_sd_map(hd, perturb_m=float(g["frame"]["perturb_m"]), seed=seed)
    return MapContext(name, g["split"][name], seed, hd, sd, g)


def split_drives(timestamps: np.ndarray) -> list[tuple[int, np.ndarray]]:
    """(drive index k, frame indices) per drive: frames of drive k have timestamps in [1000 k, 1000 (k+1))."""
    t = np.asarray(timestamps, float)
    if t.size and np.any(np.diff(t) <= 0):
        raise ValueError("poses.csv: timestamps are not strictly increasing; expected drives in clock order")
    k = np.floor(t / DRIVE_CLOCK_S).astype(int)
    return [(int(d), np.flatnonzero(k == d)) for d in np.unique(k)]


def _dense_path(ctx: MapContext, drives, k: int, t: np.ndarray, xy: np.ndarray) -> tuple[np.ndarray, str]:
    """The driven path between the first and last frame of drive ``k`` from the drive plan, or the frame poses."""
    if drives is None or k >= len(drives):
        return xy, "frame_poses"
    from src.sim.bev.world import DriveParams, _params

    params = _params(DriveParams, ctx.generator.get("drive"))
    drive = drives[k]
    ts, s_at, pxy, _ = drive.poses(params, float(ctx.generator["frame"]["scan_period_s"]))
    rel = t - DRIVE_CLOCK_S * k
    idx = np.rint(rel / float(ctx.generator["frame"]["scan_period_s"])).astype(int)
    if idx.max() >= len(ts) or np.abs(ts[idx] - rel).max() > 1e-6 or np.abs(pxy[idx] - xy).max() > POSE_MATCH_M:
        return xy, "frame_poses"
    # the path curve is a function of arc length (lane chain + wander), so a finer time step samples it densely
    _, s_fine, fxy, _ = drive.poses(params, PATH_STEP_S)
    s0, s1 = s_at[idx[0]], s_at[idx[-1]]
    keep = (s_fine > s0) & (s_fine < s1) & ~np.isin(s_fine, s_at[idx])
    s_all = np.concatenate([s_at[idx], s_fine[keep]])
    pts = np.concatenate([xy, fxy[keep]])
    return pts[np.argsort(s_all, kind="stable")], "drive_plan"   # the frame poses are path vertices


def map_sequences(dataset: BevDataset, ctx: MapContext, min_frames: int = 2) -> list[Sequence]:
    """The sequences (drives with at least ``min_frames`` frames) of one map."""
    m = dataset.maps[ctx.name]
    p = m.poses
    try:
        drives = ctx.drives()
    except Exception:  # noqa: BLE001 - the plan only densifies the path; frame poses still give one
        drives = None
    out = []
    for k, idx in split_drives(p["timestamp"]):
        if len(idx) < min_frames:
            continue
        poses = np.stack([p["x"][idx], p["y"][idx], p["yaw"][idx]], axis=1)
        path, source = _dense_path(ctx, drives, k, p["timestamp"][idx], poses[:, :2])
        out.append(Sequence(ctx.name, m.split, k, idx, poses, p["timestamp"][idx], path, source, m))
    return out


def read_sequences(root: str | Path, splits=("val", "heldout"), maps: list[str] | None = None,
                   min_frames: int = 2) -> tuple[BevDataset, dict[str, MapContext], list[Sequence]]:
    """Open the BEV dataset at ``root``; the contexts and sequences of its maps in ``splits`` (or ``maps``)."""
    dataset = read_bev_dataset(root)
    names = [n for n, m in dataset.maps.items() if m.split in splits] if maps is None else list(maps)
    missing = [n for n in names if n not in dataset.maps]
    if missing:
        raise ValueError(f"{Path(root) / 'manifest.json'}: maps {missing} not in the dataset ({sorted(dataset.maps)})")
    if not names:
        raise ValueError(f"{Path(root) / 'manifest.json'}: no map in splits {list(splits)}")
    contexts, seqs = {}, []
    for n in names:
        contexts[n] = map_context(dataset, n)
        seqs += map_sequences(dataset, contexts[n], min_frames)
    return dataset, contexts, seqs
