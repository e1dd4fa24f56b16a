"""Torch datasets of lidar scans with road labels: the synthetic world's splits and real SemanticKITTI scans.

Each item is one scan as a dict of tensors: ``xyz`` (N, 3), ``intensity``, ``ring``, ``returned``,
``label`` (1 road, 0 not road, -1 unknown) and ``features`` (N, 5), the thesis 3.3.2 features from
``src.runtime.maplite.perception.road_features`` (the function the car runs). ``max_points`` (training only) draws a
random subset of a scan's points each time it is read, which keeps CPU steps short.
"""

from __future__ import annotations

import csv
import io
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
SPLITS = ("train", "val", "test")


def read_split(root: str | Path, split: str) -> list[str]:
    """Scan names of ``split`` in ``root/split.csv``.

    LidarFormatError names the file (and the line) for a missing file or a directory, bytes that
    are not UTF-8, a last line without its line end (a cut file), a header without ``scan`` and
    ``split``, a row with fewer or more fields than the header, a split other than train / val /
    test, a scan name that is empty or a path (it names ``scans/<name>.pcd``), a scan listed
    twice, and a file with no rows."""
    path = Path(root) / SPLIT_FILE
    if path.is_dir():
        raise LidarFormatError(f"{path}: is a directory, not the split file (expected scan,split,kind rows)")
    if not path.is_file():
        raise LidarFormatError(f"{path}: split file not found (run `python simulate.py world=lidar`)")
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise LidarFormatError(f"{path}: not UTF-8 text ({exc}); expected scan,split,kind rows") from exc
    except OSError as exc:
        raise LidarFormatError(f"{path}: cannot be read ({exc}); expected scan,split,kind rows") from exc
    if text and not text.endswith("\n"):
        raise LidarFormatError(f"{path}: the last line has no line end (a cut file?); expected scan,split,kind "
                               "rows, each ending in a newline as the world writes them")
    try:
        reader = csv.DictReader(io.StringIO(text, newline=""))
        header = reader.fieldnames
        rows = [(reader.line_num, r) for r in reader]
    except csv.Error as exc:
        raise LidarFormatError(f"{path}: not a readable CSV file ({exc}); expected scan,split,kind rows") from exc
    if header is None:
        raise LidarFormatError(f"{path}: empty file; expected a scan,split,kind header and rows")
    if not {"scan", "split"} <= set(header):
        raise LidarFormatError(f"{path}: header {header}, expected scan,split,kind")
    if not rows:
        raise LidarFormatError(f"{path}: no scans after the header; expected scan,split,kind rows")
    names, seen = [], set()
    for line, r in rows:
        name, which = r.get("scan"), r.get("split")
        if name is None or which is None or None in r:   # DictReader files extra fields under None
            n = sum(v is not None for k, v in r.items() if k is not None) + len(r.get(None) or [])
            raise LidarFormatError(f"{path}: line {line}: {n} fields for the header's {len(header)}; "
                                   "expected scan,split,kind")
        if which not in SPLITS:
            raise LidarFormatError(f"{path}: line {line}: split {which!r}; expected one of {list(SPLITS)}")
        if not name or name != Path(name).name or name in (".", ".."):
            raise LidarFormatError(f"{path}: line {line}: scan {name!r}; expected a file name stem such as 000123")
        if name in seen:
            raise LidarFormatError(f"{path}: line {line}: scan {name!r} listed twice; expected each scan once")
        seen.add(name)
        if which == split:
            names.append(name)
    return names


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
