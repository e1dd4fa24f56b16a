"""LightningModule for the six-channel BEV DeepLabv3 (thesis 4.3.2; metrics as 4.4.2, Fig. 4-5).

``python train.py model=bev_deeplab`` trains it on ``src.learning.bev_segmentation.datamodule``. Loss: cross-entropy
over the four classes with ``ignore_index`` 255, so cells without sensor data are excluded
(4.3.2), optional class weights (a list, or ``auto``: the train split's class frequencies to the
power ``-class_weight_power``, normalised to mean 1), plus ``dice_weight`` x a soft Dice loss on the
``dice_classes`` (each class's term scaled by ``dice_class_weights``, then averaged; ours: lane lines
are one cell wide and ~1 % of the cells, so the per-cell cross-entropy barely rewards finding them),
plus ``aux_weight`` x the FCN auxiliary head's loss when the network has one. AdamW with a cosine
(or poly) schedule over the run's steps.

``ema_decay`` (ours; null = off): an exponential moving average of the weights and BatchNorm
statistics (``WeightEma``), updated after every optimiser step, is what validation, the test, the
``forward`` graph (so the ONNX export and the benchmark) use; the raw weights keep training and
both live in the checkpoint (``net.*``, ``ema_net.*``), so runs resume exactly.

Validation/test log ``loss``, overall accuracy ``acc``, per-class accuracy ``acc_<class>`` (the
row-normalised confusion diagonal: per-class recall, as in Fig. 4-5) and ``miou`` over valid cells.

The datamodule's normalisation statistics and the grid (shape, resolution) are copied into
buffers at ``setup``, so they live in the checkpoint; ``onnx_metadata`` exports them with the
channel and class names, the backbone and the format version that ``src.runtime.maplite2.segmentation.segmenter``
checks. The exported graph takes normalised (B, 6, H, W) frames (NaN already 0) at the
training grid's H, W and returns class probabilities (B, 4, H, W).
"""

from __future__ import annotations

import copy
import math

import lightning as L
import numpy as np
import torch
import torch.nn.functional as F

from src.data.bev.frames import CHANNELS, CLASSES, IGNORE_INDEX, VERSION
from src.learning.road_segmentation.datamodule import plain
from src.learning.bev_segmentation.deeplab import BevDeepLab
from src.runtime.maplite2.segmentation.segmenter import ONNX_FORMAT


def confusion(pred: torch.Tensor, y: torch.Tensor, n: int, ignore: int = IGNORE_INDEX) -> torch.Tensor:
    """(n, n) counts, rows = true class, columns = predicted, over cells with y != ignore."""
    keep = y != ignore
    idx = y[keep].long() * n + pred[keep].long()
    return torch.bincount(idx, minlength=n * n).reshape(n, n)


def scores(counts: np.ndarray) -> dict:
    """Overall accuracy, per-class recall (row-normalised diagonal), per-class IoU, mIoU."""
    counts = np.asarray(counts, dtype=np.float64)
    rows, cols, diag = counts.sum(1), counts.sum(0), np.diag(counts)
    recall = np.divide(diag, rows, out=np.full_like(diag, np.nan), where=rows > 0)
    union = rows + cols - diag
    iou = np.divide(diag, union, out=np.full_like(diag, np.nan), where=union > 0)
    return {"accuracy": float(diag.sum() / max(counts.sum(), 1)), "per_class": recall, "iou": iou,
            "miou": float(np.nanmean(iou)) if np.isfinite(iou).any() else float("nan")}


def masked_dice_loss(logits: torch.Tensor, y: torch.Tensor, classes: list[int], eps: float = 1.0,
                     weights: torch.Tensor | None = None) -> torch.Tensor:
    """1 - soft Dice of ``classes`` over the cells with data, pooled over the batch; the mean over the
    classes of ``weights`` x each class's term (``weights`` None: all 1, a plain mean)."""
    keep = (y != IGNORE_INDEX).unsqueeze(1).to(logits.dtype)
    prob = torch.softmax(logits, dim=1)[:, classes] * keep
    hot = F.one_hot(torch.where(y == IGNORE_INDEX, 0, y), logits.shape[1]).permute(0, 3, 1, 2)[:, classes]
    hot = hot.to(logits.dtype) * keep
    inter, total = (prob * hot).sum((0, 2, 3)), (prob + hot).sum((0, 2, 3))
    per_class = 1 - (2 * inter + eps) / (total + eps)
    if weights is not None:
        per_class = per_class * weights.to(per_class.dtype)
    return per_class.mean()


def masked_cross_entropy(logits: torch.Tensor, y: torch.Tensor, weight: torch.Tensor | None = None) -> torch.Tensor:
    """Cross-entropy over cells with data; 0 (with a gradient path) when a batch has none."""
    if not bool((y != IGNORE_INDEX).any()):
        return logits.sum() * 0.0
    return F.cross_entropy(logits, y, weight=weight, ignore_index=IGNORE_INDEX)


class WeightEma:
    """EMA of a network's state (float parameters and buffers; integer buffers copied) into a shadow
    copy: shadow = decay x shadow + (1 - decay) x net after every step, the first step a plain copy.
    No timm-style (1 + n) / (10 + n) warm-up cap: at our ~440 steps it would cut the window to the
    last ~10 % of the steps whatever the decay; the initial weights keep decay^steps (0.99: ~1 %)."""

    def __init__(self, decay: float):
        if not 0.0 < float(decay) < 1.0:
            raise ValueError(f"model.ema_decay: {decay!r}, expected null or a number in (0, 1)")
        self.decay = float(decay)

    def rate(self, n_updates: int) -> float:
        return self.decay if n_updates > 0 else 0.0

    @torch.no_grad()
    def update(self, shadow: torch.nn.Module, net: torch.nn.Module, n_updates: int) -> None:
        d = self.rate(n_updates)
        src = net.state_dict()
        for name, avg in shadow.state_dict().items():
            cur = src[name].detach()
            if avg.dtype.is_floating_point:
                avg.mul_(d).add_(cur.to(avg.dtype), alpha=1.0 - d)
            else:
                avg.copy_(cur)


class BevSegmentationModule(L.LightningModule):
    # Defaults: configs/model/bev_deeplab.yaml's values (tests/test_config_defaults.py), except the
    # training extras beyond the thesis's plain cross-entropy, off here and on in the config: epochs
    # (None = trainer.max_epochs), class_weights, dice_weight / dice_classes, ema_decay, channels_last.
    def __init__(self, name: str = "bev_deeplab", net: dict | None = None, lr: float = 2e-3,
                 weight_decay: float = 1e-4, schedule: str = "cosine", warmup_frac: float = 0.05,
                 epochs: int | None = None, class_weights: str | list | None = None,
                 class_weight_power: float = 0.5, aux_weight: float = 0.4, dice_weight: float = 0.0,
                 dice_classes: list | None = None, dice_class_weights: list | None = None,
                 example_shape: tuple[int, int] = (128, 128), torch_threads: int | None = None,
                 ema_decay: float | None = None, channels_last: bool = False):
        super().__init__()
        net, class_weights, example_shape = plain(net), plain(class_weights), plain(example_shape)
        dice_classes = plain(dice_classes) or ["lane_line"]
        unknown = [c for c in dice_classes if c not in CLASSES]
        if unknown:
            raise ValueError(f"model.dice_classes: {unknown} not in {list(CLASSES)}")
        dice_class_weights = plain(dice_class_weights)
        if dice_class_weights is not None and (not isinstance(dice_class_weights, (list, tuple))
                                               or len(dice_class_weights) != len(dice_classes)):
            raise ValueError(f"model.dice_class_weights: {dice_class_weights!r}, expected null or a list of "
                             f"{len(dice_classes)} numbers aligned with model.dice_classes")
        if schedule not in ("cosine", "poly", "constant"):
            raise ValueError(f"model.schedule: {schedule!r}, expected 'cosine', 'poly' or 'constant'")
        if isinstance(class_weights, str) and class_weights != "auto":
            raise ValueError(f"model.class_weights: {class_weights!r}, expected null, 'auto' or a list of {len(CLASSES)}")
        if isinstance(class_weights, list) and len(class_weights) != len(CLASSES):
            raise ValueError(f"model.class_weights: {len(class_weights)} values, expected {len(CLASSES)}")
        self.save_hyperparameters()
        self._dice_idx = [CLASSES.index(c) for c in dice_classes]
        self._dice_w = None if dice_class_weights is None else torch.tensor([float(w) for w in dice_class_weights])
        self.net = BevDeepLab(in_channels=len(CHANNELS), num_classes=len(CLASSES), **(net or {}))
        self._ema = WeightEma(ema_decay) if ema_decay is not None else None
        self.ema_net = None
        if self._ema is not None:
            self.ema_net = copy.deepcopy(self.net).requires_grad_(False)
            self.register_buffer("ema_updates", torch.zeros((), dtype=torch.long))
        self.register_buffer("norm_mean", torch.zeros(len(CHANNELS)))
        self.register_buffer("norm_std", torch.ones(len(CHANNELS)))
        self.register_buffer("class_weight", torch.ones(len(CLASSES)))
        self.register_buffer("grid_shape", torch.tensor(list(example_shape), dtype=torch.long))
        self.register_buffer("resolution_m", torch.tensor(0.2, dtype=torch.float64))  # thesis-scale 0.2 m cells (ours)
        self.register_buffer("has_stats", torch.zeros((), dtype=torch.bool))
        if isinstance(class_weights, list):
            self.class_weight.copy_(torch.tensor(class_weights, dtype=torch.float32))
        if torch_threads:
            torch.set_num_threads(int(torch_threads))

    # ---- statistics from the datamodule ----------------------------------------------
    def set_stats(self, stats: dict) -> None:
        self.norm_mean.copy_(torch.tensor(stats["mean"], dtype=torch.float32))
        self.norm_std.copy_(torch.tensor(stats["std"], dtype=torch.float32))
        if "shape" in stats:
            self.grid_shape.copy_(torch.tensor(stats["shape"], dtype=torch.long))
        if "resolution_m" in stats:
            self.resolution_m.fill_(float(stats["resolution_m"]))
        if self.hparams.class_weights == "auto":
            freq = torch.tensor(stats["class_frequency"], dtype=torch.float32).clamp_min(1e-4)
            w = freq.pow(-float(self.hparams.class_weight_power))
            self.class_weight.copy_(w / w.mean())
        self.has_stats.fill_(True)

    def setup(self, stage: str) -> None:
        # on resume the checkpoint's buffers are restored after this and win
        stats = getattr(getattr(self.trainer, "datamodule", None), "stats", None)
        if stats is not None:
            self.set_stats(stats)

    @property
    def example_input_array(self) -> torch.Tensor:
        return torch.zeros(1, len(CHANNELS), *self.grid_shape.tolist())

    # ---- network --------------------------------------------------------------------
    def eval_net(self) -> torch.nn.Module:
        """The weights that are scored and exported: the EMA copy when ``ema_decay`` is set."""
        return self.ema_net if self.ema_net is not None else self.net

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Normalised (B, 6, H, W) -> class probabilities (B, 4, H, W) (the exported graph)."""
        return torch.softmax(self.eval_net()(x), dim=1)

    def on_fit_start(self) -> None:
        if self.hparams.channels_last:
            # NHWC convolutions: with bf16 autocast on a CPU with AMX, 0.41 s instead of 0.59 s per
            # default training step (fp32 NCHW: 1.00 s); parameters keep their values and names
            self.net.to(memory_format=torch.channels_last)
            if self.ema_net is not None:
                self.ema_net.to(memory_format=torch.channels_last)

    def _layout(self, x: torch.Tensor) -> torch.Tensor:
        return x.contiguous(memory_format=torch.channels_last) if self.hparams.channels_last else x

    def _loss(self, x: torch.Tensor, y: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        logits, aux = self.net(self._layout(x), with_aux=True)
        # losses in float32 whatever the autocast precision (bf16 / fp16 logits lose the small
        # probabilities the class weights and Dice depend on)
        logits, aux = logits.float(), (aux.float() if aux is not None else None)
        loss = masked_cross_entropy(logits, y, self.class_weight)
        if self.hparams.dice_weight:
            loss = loss + self.hparams.dice_weight * masked_dice_loss(logits, y, self._dice_idx,
                                                                       weights=self._dice_w)
        if aux is not None and self.hparams.aux_weight:
            loss = loss + self.hparams.aux_weight * masked_cross_entropy(aux, y, self.class_weight)
        return loss, logits

    def training_step(self, batch, batch_idx):
        loss, _ = self._loss(batch["x"], batch["y"])
        self.log("train/loss", loss, prog_bar=True, batch_size=len(batch["x"]))
        return loss

    def on_train_batch_end(self, outputs, batch, batch_idx) -> None:
        if self._ema is not None:
            self._ema.update(self.ema_net, self.net, int(self.ema_updates))
            self.ema_updates += 1

    def on_train_epoch_end(self) -> None:
        # the model's own epoch budget (configs/trainer comes later in the defaults and sets max_epochs)
        if self.hparams.epochs and self.current_epoch + 1 >= self.hparams.epochs:
            self.trainer.should_stop = True

    # ---- evaluation -------------------------------------------------------------------
    def _eval_start(self) -> None:
        self._counts = torch.zeros(len(CLASSES), len(CLASSES), dtype=torch.long)

    def _eval_step(self, stage: str, batch) -> None:
        logits = self.eval_net()(self._layout(batch["x"])).float()
        loss = masked_cross_entropy(logits, batch["y"], self.class_weight)
        self.log(f"{stage}/loss", loss, batch_size=len(batch["x"]))
        self._counts += confusion(logits.argmax(1), batch["y"], len(CLASSES)).cpu()

    def _eval_end(self, stage: str) -> None:
        s = scores(self._counts.numpy())
        self.log(f"{stage}/acc", s["accuracy"], prog_bar=True)
        self.log(f"{stage}/miou", s["miou"])
        for name, value in zip(CLASSES, s["per_class"]):
            self.log(f"{stage}/acc_{name}", float(value) if math.isfinite(value) else 0.0)

    def on_validation_epoch_start(self):
        self._eval_start()

    def validation_step(self, batch, batch_idx):
        self._eval_step("val", batch)

    def on_validation_epoch_end(self):
        self._eval_end("val")

    def on_test_epoch_start(self):
        self._eval_start()

    def test_step(self, batch, batch_idx):
        self._eval_step("test", batch)

    def on_test_epoch_end(self):
        self._eval_end("test")

    # ---- optimisation -------------------------------------------------------------------
    def _total_steps(self) -> int:
        t = self.trainer
        total = int(t.estimated_stepping_batches)
        if self.hparams.epochs and t.max_epochs and t.max_epochs > 0 and self.hparams.epochs < t.max_epochs:
            total = math.ceil(total * self.hparams.epochs / t.max_epochs)
        return max(total, 1)

    def configure_optimizers(self):
        params = [p for p in self.parameters() if p.requires_grad]  # not the EMA copy
        opt = torch.optim.AdamW(params, lr=self.hparams.lr, weight_decay=self.hparams.weight_decay)
        if self.hparams.schedule == "constant":
            return opt
        total = self._total_steps() if self._trainer is not None else 1000
        warm = max(int(self.hparams.warmup_frac * total), 1)
        power = 0.9  # DeepLab's poly schedule

        def factor(step: int) -> float:
            if step < warm:
                return (step + 1) / warm
            p = min((step - warm) / max(total - warm, 1), 1.0)
            return 0.5 * (1 + math.cos(math.pi * p)) if self.hparams.schedule == "cosine" else (1 - p) ** power

        sched = torch.optim.lr_scheduler.LambdaLR(opt, factor)
        return {"optimizer": opt, "lr_scheduler": {"scheduler": sched, "interval": "step"}}

    # ---- export (src/tasks/export.py) ------------------------------------------------------
    def onnx_io_names(self) -> tuple[list[str], list[str]]:
        return ["bev"], ["probabilities"]

    def onnx_metadata(self) -> dict:
        return {"model": "bev_deeplab", "format": ONNX_FORMAT, "format_version": VERSION, "input": "bev",
                "channels": list(CHANNELS), "classes": list(CLASSES), "ignore_index": IGNORE_INDEX,
                "input_shape": [None, len(CHANNELS), *self.grid_shape.tolist()],
                "norm_mean": [float(v) for v in self.norm_mean], "norm_std": [float(v) for v in self.norm_std],
                "resolution_m": float(self.resolution_m), "grid_shape": self.grid_shape.tolist(),
                "backbone": (self.hparams.net or {}).get("backbone", "resnet18"),
                "nan_fill": 0.0, "output": "probabilities"}
