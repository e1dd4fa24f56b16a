"""LightningDataModule for BEV semantic segmentation (thesis 4.3.2): the BEV world's train/val/heldout maps.

Training items are whole frames (``crop: null``, the default: intersections need the context) or
random ``crop`` x ``crop`` windows drawn where the frame has data, always at the native 0.2 m
resolution (the thin lane lines need it), rotated by a multiple of 90 degrees and mirrored left-right.
Both keep the grid convention's meaning (a rigid motion of the vehicle frame) and leave the
unsigned SDT distances valid. Validation and held-out items are whole frames, unaugmented.

Each item: ``x`` (6, h, w) float32 normalised per channel with the train split's mean and std,
NaN (no sensor data) replaced by 0, and ``y`` (h, w) int64 labels with ``ignore_index`` where
the frame had no data (label 255 or every sensor channel NaN): the loss mask. The statistics
(``stats``: channel mean, std and train class frequencies) are computed once in ``setup``
from up to ``stats_frames`` train frames; the LightningModule copies them into its checkpoint
and ONNX metadata. Crops are drawn from per-(seed, epoch, index) generators by the sampler in
the main process, so runs are deterministic by ``seed`` whatever ``num_workers``; ``oversample``
({class: factor}) draws the train frames that contain a class factor x as often (ours: intersections
exist only in one train map).
``prepare_data`` only checks that ``root`` holds a BEV world (its manifest) and names the command
that writes it (``python simulate.py world=<world> world.root=<root>`` plus ``world_overrides``);
``python train.py model=bev_deeplab`` runs that command first when ``data.generate_if_missing``
(the train task's data step, src/tasks/requirements.py; not an argument here).
"""

from __future__ import annotations

from pathlib import Path

import lightning as L
import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset, Sampler

from src.data.bev.frames import (
    CHANNELS,
    IGNORE_INDEX,
    MANIFEST,
    BevMap,
    read_bev_dataset,
)
from src.runtime.maplite2.segmentation.segmenter import no_data, normalise


def channel_stats(maps: list[BevMap], n_classes: int, max_frames: int = 64) -> dict:
    """Per-channel mean/std over cells with data and class frequencies over labelled cells."""
    frames = [(m, i) for m in maps for i in range(len(m))]
    if not frames:
        raise ValueError("BEV train split has no frames; cannot compute normalisation statistics")
    pick = np.linspace(0, len(frames) - 1, min(max_frames, len(frames))).round().astype(int)
    s1, s2, n = np.zeros(len(CHANNELS)), np.zeros(len(CHANNELS)), np.zeros(len(CHANNELS))
    counts = np.zeros(n_classes)
    for k in pick:
        m, i = frames[k]
        bev = np.asarray(m.bev[i], dtype=np.float64)
        ok = ~np.isnan(bev)
        s1 += np.where(ok, bev, 0).sum(axis=(1, 2))
        s2 += np.where(ok, bev * bev, 0).sum(axis=(1, 2))
        n += ok.sum(axis=(1, 2))
        lab = np.asarray(m.labels[i])
        counts += np.bincount(lab[lab < n_classes], minlength=n_classes)[:n_classes]
    mean = s1 / np.maximum(n, 1)
    std = np.sqrt(np.maximum(s2 / np.maximum(n, 1) - mean**2, 0))
    std = np.where(std > 1e-6, std, 1.0)
    return {"mean": mean.tolist(), "std": std.tolist(), "class_frequency": (counts / max(counts.sum(), 1)).tolist()}


def frame_weights(index: list[tuple[BevMap, int]], classes: list[str], oversample: dict | None) -> np.ndarray | None:
    """Per-frame sampling weights: the product of ``oversample[c]`` over the classes c the frame's labels
    contain (None when ``oversample`` is empty: uniform shuffles)."""
    if not oversample:
        return None
    unknown = [c for c in oversample if c not in classes]
    if unknown:
        raise ValueError(f"data.oversample: {unknown} not in the dataset's classes {classes}")
    ids = {classes.index(c): float(f) for c, f in oversample.items()}
    w = np.ones(len(index))
    for k, (m, i) in enumerate(index):
        present = np.unique(np.asarray(m.labels[i]))
        for c, f in ids.items():
            if c in present:
                w[k] *= f
    return w


def target(labels: np.ndarray, bev: np.ndarray, n_classes: int) -> np.ndarray:
    y = np.asarray(labels).astype(np.int64)
    y[no_data(bev) | (y >= n_classes)] = IGNORE_INDEX
    return y


class BevFrames(Dataset):
    """Whole frames of some maps (validation / held-out): index -> {"x", "y", "map", "frame"}."""

    def __init__(self, maps: list[BevMap], stats: dict, n_classes: int = 4, limit: int | None = None):
        self.index = [(m, i) for m in maps for i in range(len(m))]
        if limit is not None and len(self.index) > limit:
            self.index = [self.index[k] for k in np.linspace(0, len(self.index) - 1, limit).round().astype(int)]
        self.mean, self.std = np.asarray(stats["mean"], np.float32), np.asarray(stats["std"], np.float32)
        self.n_classes = n_classes

    def __len__(self) -> int:
        return len(self.index)

    def __getitem__(self, k: int) -> dict:
        m, i = self.index[k]
        bev = np.asarray(m.bev[i], dtype=np.float32)
        return {"x": torch.from_numpy(normalise(bev, self.mean, self.std)),
                "y": torch.from_numpy(target(m.labels[i], bev, self.n_classes)), "map": m.name, "frame": i}


class BevCrops(BevFrames):
    """Random augmented crops of the train frames: (index, seed) -> {"x", "y"}."""

    def __init__(self, maps: list[BevMap], stats: dict, crop: int | None, n_classes: int = 4, rotate: bool = True,
                 flip: bool = True, min_valid: float = 0.25, tries: int = 8):
        super().__init__(maps, stats, n_classes)
        self.crop, self.rotate, self.flip, self.min_valid, self.tries = crop, rotate, flip, min_valid, tries

    def __getitem__(self, item) -> dict:
        k, seed = item if isinstance(item, tuple) else (item, item)
        m, i = self.index[k]
        rng = np.random.default_rng(seed)
        bev, labels = m.bev[i], m.labels[i]
        h, w = labels.shape
        if self.crop and self.crop < max(h, w):
            c = min(self.crop, h, w)
            for _ in range(self.tries):  # prefer windows that saw something
                r0, c0 = int(rng.integers(0, h - c + 1)), int(rng.integers(0, w - c + 1))
                if (labels[r0:r0 + c, c0:c0 + c] != IGNORE_INDEX).mean() >= self.min_valid:
                    break
            bev, labels = bev[:, r0:r0 + c, c0:c0 + c], labels[r0:r0 + c, c0:c0 + c]
        bev = np.asarray(bev, dtype=np.float32)
        y = target(labels, bev, self.n_classes)
        x = normalise(bev, self.mean, self.std)
        if self.rotate:
            # a square window turns by any multiple of 90 degrees; a non-square frame only by 180
            k90 = int(rng.integers(0, 4)) if x.shape[1] == x.shape[2] else 2 * int(rng.integers(0, 2))
            x, y = np.rot90(x, k90, axes=(1, 2)), np.rot90(y, k90)
        if self.flip and rng.random() < 0.5:
            x, y = x[:, :, ::-1], y[:, ::-1]  # mirror y -> -y (left-right)
        return {"x": torch.from_numpy(np.ascontiguousarray(x)), "y": torch.from_numpy(np.ascontiguousarray(y))}


class SeededSampler(Sampler):
    """Shuffled (index, seed) pairs, ``per_epoch`` of them; a new deterministic draw every epoch.

    With ``weights`` (one per index) each epoch's indices are drawn in proportion to them, without
    replacement while ``per_epoch`` <= n (with replacement beyond)."""

    def __init__(self, n: int, per_epoch: int, seed: int, weights: np.ndarray | None = None):
        self.n, self.per_epoch, self.seed, self.epoch = n, per_epoch, seed, 0
        self.p = None
        if weights is not None:
            w = np.asarray(weights, dtype=np.float64)
            if w.shape != (n,) or (w < 0).any() or w.sum() <= 0:
                raise ValueError(f"SeededSampler: weights must be {n} non-negative numbers, not all 0")
            self.p = w / w.sum()

    def __len__(self) -> int:
        return self.per_epoch

    def __iter__(self):
        rng = np.random.default_rng([self.seed, self.epoch])
        self.epoch += 1
        if self.p is not None:
            replace = self.per_epoch > int((self.p > 0).sum())
            order = rng.choice(self.n, size=self.per_epoch, replace=replace, p=self.p)
            seeds = rng.integers(0, 2**62, size=self.per_epoch)
            return iter(zip(order.tolist(), seeds.tolist()))
        order = np.concatenate([rng.permutation(self.n) for _ in range(-(-self.per_epoch // self.n))])[:self.per_epoch]
        seeds = rng.integers(0, 2**62, size=self.per_epoch)
        return iter(zip(order.tolist(), seeds.tolist()))


def _collate(items: list[dict]) -> dict:
    out = {"x": torch.stack([it["x"] for it in items]), "y": torch.stack([it["y"] for it in items])}
    if "map" in items[0]:
        out["map"], out["frame"] = [it["map"] for it in items], torch.tensor([it["frame"] for it in items])
    return out


class BevDataModule(L.LightningDataModule):
    def __init__(self, root: str, crop: int | None = None, batch_size: int = 2, crops_per_epoch: int = 352,
                 val_batch_size: int = 2, limit_val: int | None = 16, limit_test: int | None = None,
                 rotate: bool = True, flip: bool = True, min_valid: float = 0.25, stats_frames: int = 64,
                 num_workers: int = 0, seed: int = 0, world_overrides: tuple = (), oversample: dict | None = None,
                 world: str = "bev_osm"):
        """Defaults are configs/data/bev.yaml's (the reasons are there); ``root`` has none: the world's folder."""
        super().__init__()
        from src.learning.road_segmentation.datamodule import plain

        oversample = plain(oversample)
        if oversample is not None and (not isinstance(oversample, dict) or any(
                not isinstance(v, (int, float)) or v <= 0 for v in oversample.values())):
            raise ValueError(f"data.oversample: {oversample!r}, expected null or a mapping class name -> factor > 0")

        world_overrides = plain(world_overrides)
        self.save_hyperparameters()
        self.stats: dict | None = None

    def world_command(self) -> str:
        """The command that writes this datamodule's BEV world at ``root``."""
        h = self.hparams
        return " ".join(["python simulate.py", f"world={h.world}", f"world.root={Path(h.root).resolve()}",
                         *(h.world_overrides or [])])

    def prepare_data(self) -> None:
        if not (Path(self.hparams.root) / MANIFEST).is_file():
            raise FileNotFoundError(f"{self.hparams.root}/{MANIFEST}: no BEV dataset; run `{self.world_command()}` "
                                    "(train.py runs it first with data.generate_if_missing=true)")

    def setup(self, stage: str | None = None) -> None:
        h = self.hparams
        self.dataset = read_bev_dataset(h.root)
        n_classes = len(self.dataset.classes)
        train, val, held = (self.dataset.split(s) for s in ("train", "val", "heldout"))
        if not train:
            raise ValueError(f"{h.root}/{MANIFEST}: no map with split 'train'")
        self.stats = channel_stats(train, n_classes, h.stats_frames)
        self.stats.update(resolution_m=self.dataset.resolution_m, shape=list(self.dataset.shape))
        self.train_set = BevCrops(train, self.stats, h.crop, n_classes, h.rotate, h.flip, h.min_valid)
        self.val_set = BevFrames(val or held, self.stats, n_classes, h.limit_val)
        self.test_set = BevFrames(held or val, self.stats, n_classes, h.limit_test)
        self.heldout_map = (held or val)[0].name if (held or val) else None
        self.train_weights = frame_weights(self.train_set.index, list(self.dataset.classes), h.oversample)

    def train_dataloader(self):
        sampler = SeededSampler(len(self.train_set), self.hparams.crops_per_epoch, self.hparams.seed,
                                self.train_weights)
        return DataLoader(self.train_set, batch_size=self.hparams.batch_size, sampler=sampler, collate_fn=_collate,
                          num_workers=self.hparams.num_workers, drop_last=True)

    def _eval_loader(self, ds):
        return DataLoader(ds, batch_size=self.hparams.val_batch_size, shuffle=False, collate_fn=_collate,
                          num_workers=self.hparams.num_workers)

    def val_dataloader(self):
        return self._eval_loader(self.val_set)

    def test_dataloader(self):
        return self._eval_loader(self.test_set)
