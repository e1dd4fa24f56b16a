"""LightningDataModule of LGPRNet windows (thesis 5.6.3; samples from ``src.learning.lgprnet.windows``).

The packed runs are read as they are: ``python train.py model=lgprnet`` packs the dataset at
``root`` into ``packed_dir`` first (the GROUNDED data step, src/tasks/data.py, which also reads
``data.generate_if_missing``, not an argument here); ``prepare_data`` only checks that the packs
exist and names that command when they do not. Each item of a split's dataset is a whole
batch drawn from ``np.random.default_rng([seed, split, index])``, so batches do not depend on the
number of workers; the training sampler shifts the indices by epoch (Lightning calls
``set_epoch``), so every epoch sees fresh windows and a rerun with the same seed sees the same.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import lightning as L
import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset, Sampler

from src.learning.lgprnet.windows import RouteSplit, WindowSampler, select_pairs
from src.runtime.lgpr.windows import WindowGeometry

SPLITS = {"train": 0, "val": 1, "test": 2}


class WindowBatches(Dataset):
    """Item i: one batch of ``batch_size`` windows, a pure function of (seed, split, i)."""

    def __init__(self, sampler: WindowSampler, batch_size: int, n_batches: int, seed: int, split: str):
        self.sampler, self.batch_size, self.n_batches = sampler, batch_size, n_batches
        self.seed, self.split = seed, SPLITS[split]

    def __len__(self) -> int:
        return self.n_batches

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        rng = np.random.default_rng([self.seed, self.split, int(i)])
        return {k: torch.from_numpy(v) for k, v in self.sampler.batch(rng, self.batch_size).items()}


class EpochSampler(Sampler[int]):
    """Indices ``epoch * n .. epoch * n + n - 1``: fresh, reproducible batches every epoch."""

    def __init__(self, n: int):
        self.n, self.epoch = n, 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def __iter__(self):
        return iter(range(self.epoch * self.n, (self.epoch + 1) * self.n))

    def __len__(self) -> int:
        return self.n


class LGPRWindowDataModule(L.LightningDataModule):
    """LGPRNet windows from packed GROUNDED runs, split by route (Table A.1 spirit)."""

    def __init__(self, root: str, packed_dir: str, routes: Mapping[str, Any], geometry: Mapping[str, Any],
                 kinds=("gmr",), batch_size: int = 64, train_batches: int = 100, val_batches: int = 8,
                 test_batches: int = 32, miss_fraction: float = 0.25, miss_margin_m=(0.5, 3.5),
                 array_offset_m: float = 1.10, pairs_per_batch: int = 8, num_workers: int = 0, seed: int = 0):
        """Defaults are configs/data/lgpr_windows.yaml's (batches per epoch CPU-sized there)."""
        super().__init__()
        self.root, self.packed_dir, self.kinds = Path(root), Path(packed_dir), tuple(kinds)
        self.split = RouteSplit(*(tuple(int(r) for r in routes[k]) for k in ("train", "val", "test")))
        self.geom = WindowGeometry(**dict(geometry))
        self.batch_size, self.num_workers, self.seed = batch_size, num_workers, seed
        self.n_batches = {"train": train_batches, "val": val_batches, "test": test_batches}
        self.miss_fraction, self.miss_margin_m, self.array_offset_m = miss_fraction, tuple(miss_margin_m), array_offset_m
        self.pairs_per_batch = pairs_per_batch
        self.samplers: dict[str, WindowSampler] = {}

    @property
    def packed_root(self) -> Path:
        return self.packed_dir / self.root.resolve().name

    def prepare_data(self) -> None:
        from src.data.grounded.packer import MANIFEST

        if not any(self.packed_root.glob(f"run_*/{MANIFEST}")):
            raise FileNotFoundError(f"{self.packed_root}: no packed GROUNDED runs; run `python train.py data_only=true "
                                    f"data.root={self.root} data.packed_dir={self.packed_dir}` (python train.py "
                                    "model=lgprnet packs them before training)")

    def sampler(self, split: str) -> WindowSampler:
        if split not in self.samplers:
            from src.data.grounded.reader import parse_runs_csv

            runs = parse_runs_csv(self.root / "runs.csv")
            self.samplers[split] = WindowSampler(
                select_pairs(runs, self.split, split), self.packed_root, self.geom,
                miss_fraction=self.miss_fraction, miss_margin_m=self.miss_margin_m, kind=self.kinds[0],
                array_offset_m=self.array_offset_m, pairs_per_batch=self.pairs_per_batch)
        return self.samplers[split]

    def setup(self, stage: str | None = None) -> None:
        wanted = {"fit": ("train", "val"), "validate": ("val",), "test": ("test",)}.get(stage or "", tuple(SPLITS))
        for split in wanted:
            self.sampler(split)

    def _loader(self, split: str) -> DataLoader:
        ds = WindowBatches(self.sampler(split), self.batch_size, self.n_batches[split], self.seed, split)
        sampler = EpochSampler(len(ds)) if split == "train" else None
        return DataLoader(ds, batch_size=None, sampler=sampler, num_workers=self.num_workers,
                          persistent_workers=self.num_workers > 0)

    def train_dataloader(self) -> DataLoader:
        return self._loader("train")

    def val_dataloader(self) -> DataLoader:
        return self._loader("val")

    def test_dataloader(self) -> DataLoader:
        return self._loader("test")
