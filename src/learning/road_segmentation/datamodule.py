"""LightningDataModule for lidar road segmentation: the same data for the SVM, SparseConvNet and PointNet (thesis 3.4.2).

``source=synthetic`` (default) reads the lidar world's train/val/test splits from ``root``;
``prepare_data`` only checks that it is there and names the command that writes it
(``python simulate.py world=lidar``; ``python train.py model=<svm|pointnet|sparseconv>`` runs it
first when ``data.generate_if_missing``, src/tasks/requirements.py). ``source=semantickitti``
reads real scans from ``semantickitti_dir`` (None: ``<real data>/lidar_semantickitti``,
src.utils.paths.real_data_dir; fine-tuning: train on ``train_scans``, test on ``test_scans``).
Batches hold one scan each (scans differ in size).
"""

from __future__ import annotations

from pathlib import Path

import lightning as L
from torch.utils.data import DataLoader

from src.learning.road_segmentation.dataset import SPLIT_FILE, SemanticKittiDataset, SyntheticLidarDataset
from src.utils.paths import real_data_dir


def plain(value):
    """Hydra passes DictConfig/ListConfig; hparams must be plain Python so checkpoints load with weights_only."""
    from omegaconf import DictConfig, ListConfig, OmegaConf

    return OmegaConf.to_container(value, resolve=True) if isinstance(value, (DictConfig, ListConfig)) else value


def _first(batch):
    return batch[0]


class LidarDataModule(L.LightningDataModule):
    def __init__(self, root: str | None = None, source: str = "synthetic", max_points: int | None = 30000,
                 window: tuple[int, int] = (1, 9), limit_train: int | None = None, limit_val: int | None = None,
                 limit_test: int | None = None, semantickitti_dir: str | None = None,
                 train_scans: tuple[str, ...] = ("000000",), val_scans: tuple[str, ...] = ("000000",),
                 test_scans: tuple[str, ...] = ("000001",), num_workers: int = 0, seed: int = 0):
        """``root``: the lidar world's folder (required with source=synthetic)."""
        super().__init__()
        window, train_scans, val_scans, test_scans = (plain(v) for v in (window, train_scans, val_scans, test_scans))
        if source not in ("synthetic", "semantickitti"):
            raise ValueError(f"data.source: {source!r}, expected 'synthetic' or 'semantickitti'")
        if source == "synthetic" and root is None:
            raise ValueError("data.root: None; source=synthetic reads the lidar world's folder (e.g. data/lidar_synth)")
        if semantickitti_dir is None:
            semantickitti_dir = str(real_data_dir() / "lidar_semantickitti")
        self.save_hyperparameters()

    def prepare_data(self) -> None:
        h = self.hparams
        if h.source == "synthetic" and not (Path(h.root) / SPLIT_FILE).is_file():
            raise FileNotFoundError(f"{Path(h.root) / SPLIT_FILE}: no lidar world; run `python simulate.py world=lidar "
                                    f"world.root={Path(h.root).resolve()}` (python train.py runs it first with "
                                    "data.generate_if_missing=true)")

    def _dataset(self, stage: str):
        h = self.hparams
        train = stage == "train"
        if h.source == "semantickitti":
            names = {"train": h.train_scans, "val": h.val_scans, "test": h.test_scans}[stage]
            return SemanticKittiDataset(h.semantickitti_dir, list(names), h.max_points if train else None, h.window, h.seed)
        limit = {"train": h.limit_train, "val": h.limit_val, "test": h.limit_test}[stage]
        return SyntheticLidarDataset(h.root, stage, h.max_points if train else None, h.window, h.seed, limit)

    def setup(self, stage: str | None = None) -> None:
        self.train_set, self.val_set = self._dataset("train"), self._dataset("val")
        self.test_set = self._dataset("test")

    def _loader(self, ds, shuffle: bool):
        return DataLoader(ds, batch_size=1, shuffle=shuffle, collate_fn=_first, num_workers=self.hparams.num_workers)

    def train_dataloader(self):
        return self._loader(self.train_set, True)

    def val_dataloader(self):
        return self._loader(self.val_set, False)

    def test_dataloader(self):
        return self._loader(self.test_set, False)
