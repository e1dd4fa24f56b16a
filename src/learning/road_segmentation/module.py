"""LightningModules for lidar road segmentation (thesis 3.3.2, 3.4.2): the SVM wrapper and the two networks.

All three train through ``python train.py model=svm|pointnet|sparseconv`` on the same datamodule
(``src.learning.road_segmentation.datamodule``) and log ``val/loss`` and ``val/f1`` (road F1 over returned,
labelled points, pooled over the validation scans).

- ``RoadSVMModule``: not gradient-trained. ``on_fit_start`` gathers the training scans' features
  and fits the class-balanced LinearSVC (``src.learning.road_segmentation.svm``) once; the one epoch that
  follows only validates. Its weights live in buffers, so Lightning checkpoints and
  ``export.py`` treat it like any network.
- ``RoadNetModule``: PointNet (``net.arch=pointnet``, exportable to ONNX) or the sparse U-Net
  (``net.arch=sparseconv``, spconv, not exportable); class-balanced BCE over labelled points;
  ``epochs`` caps training (the trainer config, merged after the model's, sets ``max_epochs``).
"""

from __future__ import annotations

import lightning as L
import numpy as np
import torch
import torch.nn.functional as F

from src.learning.road_segmentation.datamodule import plain
from src.evaluation.metrics.road_segmentation import Counts
from src.learning.road_segmentation.svm import LinearRoadSVM, fit_linear_svm
from src.runtime.maplite.perception.road_features import DEFAULT_WINDOW, FEATURE_NAMES

CLASS_NAMES = ["not_road", "road"]
POINTNET_INPUTS = ("x", "y", "z", "intensity", "non_return")
SPARSECONV_INPUTS = ("z", "log_variance", "intensity", "non_return")


def pointnet_inputs(batch: dict) -> torch.Tensor:
    f = batch["features"]
    return torch.cat([batch["xyz"], f[:, 2:3], f[:, 3:4]], dim=1)


def sparseconv_inputs(batch: dict) -> torch.Tensor:
    f = batch["features"]
    return torch.stack([f[:, 0], torch.log(f[:, 1].clamp_min(0) + 1e-4), f[:, 2], f[:, 3]], dim=1)


class _RoadMetrics:
    """Shared validation/test bookkeeping: pooled counts over returned, labelled points."""

    def _reset(self, stage: str) -> None:
        self._counts = {**getattr(self, "_counts", {}), stage: Counts()}

    def _score(self, stage: str, batch: dict, logits: torch.Tensor) -> None:
        label = batch["label"].cpu().numpy()
        self._counts[stage].add(logits.detach().cpu().numpy() > 0, label, batch["returned"].cpu().numpy())

    def _log_counts(self, stage: str) -> None:
        m = self._counts[stage].metrics()
        for key in ("precision", "recall", "f1", "accuracy"):
            self.log(f"{stage}/{key}", float(m[key]), prog_bar=key == "f1")

    # validation/test hooks shared by both modules; each defines _eval_step(stage, batch)
    def on_validation_epoch_start(self):
        self._reset("val")

    def validation_step(self, batch, batch_idx):
        self._eval_step("val", batch)

    def on_validation_epoch_end(self):
        self._log_counts("val")

    def on_test_epoch_start(self):
        self._reset("test")

    def test_step(self, batch, batch_idx):
        self._eval_step("test", batch)

    def on_test_epoch_end(self):
        self._log_counts("test")


def balanced_bce(logits: torch.Tensor, label: torch.Tensor) -> torch.Tensor:
    keep = label >= 0
    y = label[keep].float()
    pos = y.sum().clamp_min(1.0)
    weight = torch.where(y > 0, (len(y) - pos) / pos, torch.ones_like(y)).clamp(max=20.0)
    return F.binary_cross_entropy_with_logits(logits[keep], y, weight=weight)



class RoadSVMModule(_RoadMetrics, L.LightningModule):
    def __init__(self, name: str = "svm", c: float = 0.1, max_samples: int = 400_000, n_lasers: int = 64,
                 window: tuple[int, int] = DEFAULT_WINDOW, seed: int = 0):
        super().__init__()
        window = plain(window)  # checkpoints load with weights_only: no omegaconf objects in hparams
        self.save_hyperparameters()
        self.automatic_optimization = False
        self.net = LinearRoadSVM(n_lasers)
        self.register_buffer("fitted", torch.zeros((), dtype=torch.bool))
        self.example_input_array = torch.cat([torch.rand(16, 4), torch.randint(0, n_lasers, (16, 1)).float()], dim=1)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        return self.net(features)

    def fit_svm(self, loader) -> None:
        feats, labels = [], []
        for batch in loader:
            feats.append(batch["features"].numpy())
            labels.append(batch["label"].numpy())
        fit = fit_linear_svm(np.concatenate(feats), np.concatenate(labels), self.hparams.c, self.hparams.max_samples,
                             self.hparams.n_lasers, self.hparams.seed)
        self.net.load_fit(fit)
        self.fitted.fill_(True)

    def on_fit_start(self) -> None:
        if not bool(self.fitted):
            self.fit_svm(self.trainer.datamodule.train_dataloader())

    def training_step(self, batch, batch_idx):
        return None  # fitted in on_fit_start; the epoch only runs validation

    def on_train_epoch_end(self) -> None:
        self.trainer.should_stop = True  # one epoch, whatever trainer.max_epochs says

    def _eval_step(self, stage: str, batch) -> None:
        scores = self(batch["features"])
        keep = batch["label"] >= 0
        y = batch["label"][keep].float() * 2 - 1
        self.log(f"{stage}/loss", torch.clamp(1 - y * scores[keep], min=0).square().mean(), batch_size=1)
        self._score(stage, batch, scores)

    def configure_optimizers(self):
        return None

    def onnx_io_names(self):
        return ["features"], ["scores"]

    def onnx_metadata(self) -> dict:
        return {"model": "svm", "input": "features", "input_shape": [None, 5], "feature_names": list(FEATURE_NAMES),
                "n_lasers": self.hparams.n_lasers, "window": list(self.hparams.window), "class_names": CLASS_NAMES,
                "threshold": 0.0}


class RoadNetModule(_RoadMetrics, L.LightningModule):
    # Defaults: configs/model/pointnet.yaml's values (tests/test_config_defaults.py); epochs None =
    # trainer.max_epochs. configs/model/sparseconv.yaml sets its own name, arch, lr and epochs.
    def __init__(self, name: str = "pointnet", arch: str = "pointnet", net: dict | None = None, lr: float = 2e-3,
                 weight_decay: float = 1e-4, window: tuple[int, int] = DEFAULT_WINDOW, n_lasers: int = 64,
                 epochs: int | None = None):
        super().__init__()
        net, window = plain(net), plain(window)  # checkpoints load with weights_only: plain hparams only
        self.save_hyperparameters()
        kwargs = dict(net or {})
        if arch == "pointnet":
            from src.learning.road_segmentation.pointnet import PointNetSeg

            self.net = PointNetSeg(in_channels=len(POINTNET_INPUTS), **kwargs)
            self.example_input_array = torch.randn(64, len(POINTNET_INPUTS))
        elif arch == "sparseconv":
            from src.learning.road_segmentation.sparseconv_unet import SparseConvUNet

            self.net = SparseConvUNet(in_channels=len(SPARSECONV_INPUTS), **kwargs)
        else:
            raise ValueError(f"model.arch: {arch!r}, expected 'pointnet' or 'sparseconv'")

    def forward(self, *inputs: torch.Tensor) -> torch.Tensor:
        return self.net(*inputs)

    def logits(self, batch: dict) -> torch.Tensor:
        if self.hparams.arch == "pointnet":
            return self.net(pointnet_inputs(batch))
        return self.net(batch["xyz"], sparseconv_inputs(batch))

    def training_step(self, batch, batch_idx):
        loss = balanced_bce(self.logits(batch), batch["label"])
        self.log("train/loss", loss, prog_bar=True, batch_size=1)
        return loss

    def on_train_epoch_end(self) -> None:
        # the model's own epoch budget (configs/trainer comes later in the defaults and sets max_epochs)
        if self.hparams.epochs and self.current_epoch + 1 >= self.hparams.epochs:
            self.trainer.should_stop = True

    def _eval_step(self, stage: str, batch) -> None:
        logits = self.logits(batch)
        self.log(f"{stage}/loss", balanced_bce(logits, batch["label"]), batch_size=1)
        self._score(stage, batch, logits)

    def configure_optimizers(self):
        return torch.optim.AdamW(self.parameters(), lr=self.hparams.lr, weight_decay=self.hparams.weight_decay)

    def onnx_io_names(self):
        if self.hparams.arch != "pointnet":
            raise NotImplementedError("sparseconv: spconv ops have no ONNX form; run it in torch")
        return ["points"], ["scores"]

    def onnx_metadata(self) -> dict:
        return {"model": "pointnet", "input": "points", "input_shape": [None, len(POINTNET_INPUTS)],
                "input_names": list(POINTNET_INPUTS), "n_lasers": self.hparams.n_lasers,
                "window": list(self.hparams.window), "class_names": CLASS_NAMES, "threshold": 0.0}
