"""Torch datasets of lidar scans with road labels: the synthetic world's splits and real SemanticKITTI scans.

Each item is one scan as a dict of tensors: ``xyz`` (N, 3), ``intensity``, ``ring``, ``returned``,
``label`` (1 road, 0 not road, -1 unknown) and ``features`` (N, 5), the thesis 3.3.2 features from
``src.runtime.maplite.perception.road_features`` (the function the car runs). ``max_points`` (training only) draws a
random subset of a scan's points each time it is read, which keeps CPU steps short.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset

from src.data.lidar.errors import LidarFormatError
from src.data.lidar.pcd import read_scan_pcd
from src.data.lidar.scan import Scan
from src.data.lidar.semantickitti import read_semantickitti
from src.runtime.maplite.perception.road_features import road_features


SPLIT_FILE = "split.csv"   # scan,split,kind rows of the lidar world (src.sim.lidar.dataset)


def read_split(root: str | Path, split: str) -> list[str]:
    """Scan names of ``split`` in ``root/split.csv``."""
    path = Path(root) / SPLIT_FILE
    if not path.is_file():
        raise LidarFormatError(f"{path}: split file not found (run `python simulate.py world=lidar`)")
    with open(path, newline="") as fp:
        rows = list(csv.DictReader(fp))
    if rows and not {"scan", "split"} <= set(rows[0]):
        raise LidarFormatError(f"{path}: header {list(rows[0])}, expected scan,split,kind")
    return [r["scan"] for r in rows if r["split"] == split]


def scan_to_item(scan: Scan, window: tuple[int, int]) -> dict[str, torch.Tensor]:
    feats = road_features(scan.xyz, scan.intensity, scan.ring, scan.returned, window=window)
    return {"xyz": torch.from_numpy(scan.xyz), "intensity": torch.from_numpy(scan.intensity),
            "ring": torch.from_numpy(scan.ring.astype(np.int64)), "returned": torch.from_numpy(scan.returned),
            "label": torch.from_numpy(scan.label.astype(np.int64)), "features": torch.from_numpy(feats)}


class _ScanDataset(Dataset):
    def __init__(self, max_points: int | None, window, seed: int, cache: bool = True):
        self.max_points, self.window, self.cache = max_points, tuple(window), cache
        self._items: dict[int, dict] = {}
        self._rng = np.random.default_rng(seed)

    def _load(self, index: int) -> Scan:
        raise NotImplementedError

    def __getitem__(self, index: int) -> dict[str, torch.Tensor]:
        item = self._items.get(index)
        if item is None:
            item = scan_to_item(self._load(index), self.window)
            if self.cache:
                self._items[index] = item
        if self.max_points and len(item["label"]) > self.max_points:
            keep = torch.from_numpy(np.sort(self._rng.choice(len(item["label"]), self.max_points, replace=False)))
            item = {k: v[keep] for k, v in item.items()}
        return item


class SyntheticLidarDataset(_ScanDataset):
    """One split of the synthetic lidar world written by ``simulate.py world=lidar``."""

    def __init__(self, root: str | Path, split: str, max_points: int | None = None, window=(1, 9), seed: int = 0,
                 limit: int | None = None):
        super().__init__(max_points, window, seed)
        self.root = Path(root)
        self.names = read_split(self.root, split)[:limit]

    def __len__(self) -> int:
        return len(self.names)

    def _load(self, index: int) -> Scan:
        name = self.names[index]
        return read_scan_pcd(self.root / "scans" / f"{name}.pcd", self.root / "labels" / f"{name}.label")


class SemanticKittiDataset(_ScanDataset):
    """Real SemanticKITTI scans ``<dir>/<name>.bin`` + ``.label``."""

    def __init__(self, directory: str | Path, names: list[str], max_points: int | None = None, window=(1, 9),
                 seed: int = 0):
        super().__init__(max_points, window, seed)
        self.dir, self.names = Path(directory), list(names)

    def __len__(self) -> int:
        return len(self.names)

    def _load(self, index: int) -> Scan:
        name = self.names[index]
        return read_semantickitti(self.dir / f"{name}.bin", self.dir / f"{name}.label")
