"""LightningModule for LGPRNet (thesis 5.6.2-5.6.3, metrics of 6.3.1).

Loss (5.6.3): 0.5 main + 0.25 aux1 + 0.25 aux2 pose losses, each the mean over in-window samples
of sum_k w_k (e_k)^2 with e_k the error in metres / radians (label error times metres per label
unit) and w = Eq. 6.1's (1 lateral, 0.1 longitudinal, 10 rotation); plus ``in_window_weight``
times the binary cross-entropy of the in-window logit (beyond the thesis). Logged per split:
mean planar, lateral, longitudinal errors (m), rotation RMSE (rad), the Eq. 6.1 score per target
weather, the same errors of the "predict the window centre" baseline, and the AUC of the
in-window probability.
"""

from __future__ import annotations

from collections.abc import Sequence

import lightning as L
import numpy as np
import torch
import torch.nn.functional as F

from src.evaluation.metrics.grounded import weather_score
from src.data.grounded.layout import WEATHERS
from src.learning.lgprnet.net import POSE_NAMES, LGPRNet

#: order of the label components: longitudinal, lateral, rotation
EQ61_WEIGHTS = (0.1, 1.0, 10.0)


def _plain(value):
    from omegaconf import OmegaConf

    if OmegaConf.is_config(value):
        return OmegaConf.to_container(value, resolve=True)
    return list(value) if isinstance(value, tuple) else value


def auc(scores: np.ndarray, labels: np.ndarray) -> float:
    """Area under the ROC curve by the rank-sum statistic (ties averaged); NaN without both classes."""
    labels = labels.astype(bool)
    n_pos, n_neg = labels.sum(), (~labels).sum()
    if n_pos == 0 or n_neg == 0:
        return float("nan")
    order = np.argsort(scores, kind="mergesort")
    ranks = np.empty(len(scores), dtype=float)
    ranks[order] = np.arange(1, len(scores) + 1)
    _, inv, counts = np.unique(scores, return_inverse=True, return_counts=True)
    sums = np.bincount(inv, weights=ranks)
    ranks = (sums / counts)[inv]
    return float((ranks[labels].sum() - n_pos * (n_pos + 1) / 2) / (n_pos * n_neg))


def error_summary(err: np.ndarray) -> dict[str, float]:
    """err (M, 3) signed errors (longitudinal m, lateral m, rotation rad) -> Table 5.1 / Eq. 6.1 numbers."""
    if len(err) == 0:
        return {}
    lon, lat, _ = np.abs(err).T
    rms = np.sqrt(np.mean(err ** 2, axis=0))
    return {"mean": float(np.mean(np.hypot(lon, lat))), "lateral": float(lat.mean()), "longitudinal": float(lon.mean()),
            "yaw_rmse": float(rms[2]), "score": float(weather_score(rms[1], rms[0], rms[2]))}


class LGPRNetModule(L.LightningModule):
    """Trains ``LGPRNet``; see module docstring. Window constants live in ``geometry``."""

    # Defaults: the values of configs/model/lgprnet.yaml (the CPU-sized network, tests/test_config_defaults.py),
    # the thesis-sized one (experiment=lgprnet_full) in the comments. Off by default, on in the config:
    # stem_width (None = width), pairing_shifts, corr_shifts, lateral_refine=False, torch_threads.
    def __init__(self, geometry: dict, num_channels: int = 11, num_depth_bins: int = 369,
                 width: float = 0.125,                    # thesis: 1.0, GoogLeNet's widths
                 aux_hidden: int = 64,                    # thesis: 1024, GoogLeNet's aux fc
                 dropout: float = 0.1,                    # thesis: 0.4, GoogLeNet's
                 aux_dropout: float = 0.1,                # thesis: 0.7, GoogLeNet's
                 stem_width: float | None = None, conv1_stride: Sequence[int] = (1, 3),   # thesis-sized: (1, 2)
                 pairing_shifts: Sequence[int] = (), corr_shifts: Sequence[float] = (),
                 corr_stretches: Sequence[float] = (0.917, 0.943, 0.971, 1.0, 1.03, 1.06, 1.09),
                 corr_hidden: int = 128, lateral_refine: bool = True,
                 loss_weights: Sequence[float] = (0.5, 0.25, 0.25), pose_weights: Sequence[float] = EQ61_WEIGHTS,
                 in_window_weight: float = 0.5,
                 lr: float = 3e-3,                        # thesis-sized: 1e-3
                 weight_decay: float = 1e-4, torch_threads: int | None = None, name: str = "lgprnet"):
        super().__init__()
        # plain containers, so checkpoints load with torch.load(weights_only=True) (no omegaconf types)
        geometry, loss_weights, pose_weights = _plain(geometry), _plain(loss_weights), _plain(pose_weights)
        conv1_stride, pairing_shifts = _plain(conv1_stride), _plain(pairing_shifts)
        corr_shifts, corr_stretches = _plain(corr_shifts), _plain(corr_stretches)
        self.save_hyperparameters()
        self.geometry = dict(geometry)
        n_frames = int(self.geometry["n_window"]) + 1
        self.net = LGPRNet(n_frames, num_channels, num_depth_bins, width=width, aux_hidden=aux_hidden,
                           dropout=dropout, aux_dropout=aux_dropout, stem_width=stem_width,
                           conv1_stride=tuple(conv1_stride), pairing_shifts=tuple(pairing_shifts),
                           corr_shifts=tuple(corr_shifts), corr_stretches=tuple(corr_stretches), corr_hidden=corr_hidden,
                           lateral_refine=lateral_refine)
        self.register_buffer("pose_w", torch.tensor(list(pose_weights), dtype=torch.float32), persistent=False)
        self.example_input_array = torch.zeros(1, n_frames, num_channels, num_depth_bins)
        self._eval: dict[str, list] = {}

    def setup(self, stage: str) -> None:
        # on a small shared CPU one intra-op thread avoids spin-waiting (3x faster measured)
        if self.hparams.torch_threads:
            torch.set_num_threads(int(self.hparams.torch_threads))

    def forward(self, x: torch.Tensor):
        """Inference outputs, as exported to ONNX: pose (B, 3) in [0, 1], in-window probability (B,)."""
        pose, logit = self.net(x)[:2]
        return pose, torch.sigmoid(logit)

    # ---- loss ---------------------------------------------------------------------------
    def pose_loss(self, pred: torch.Tensor, batch: dict) -> torch.Tensor:
        mask = batch["inside"] > 0.5
        if not mask.any():
            return pred.sum() * 0.0
        e = (pred[mask] - batch["y"][mask]) * batch["scale"][mask]
        return (e.pow(2) * self.pose_w).sum(-1).mean()

    def losses(self, batch: dict) -> dict[str, torch.Tensor]:
        pose, logit, aux1, aux2 = self.net(batch["x"])
        w = self.hparams.loss_weights
        parts = {"main": self.pose_loss(pose, batch), "aux1": self.pose_loss(aux1, batch),
                 "aux2": self.pose_loss(aux2, batch),
                 "in_window": F.binary_cross_entropy_with_logits(logit, batch["inside"])}
        parts["loss"] = (w[0] * parts["main"] + w[1] * parts["aux1"] + w[2] * parts["aux2"]
                         + self.hparams.in_window_weight * parts["in_window"])
        return parts

    def training_step(self, batch: dict, batch_idx: int) -> torch.Tensor:
        parts = self.losses(batch)
        self.log_dict({f"train/{k}": v for k, v in parts.items()}, prog_bar=False, on_step=True, on_epoch=False)
        self.log("train/loss_epoch", parts["loss"], on_step=False, on_epoch=True, prog_bar=True)
        return parts["loss"]

    # ---- evaluation ---------------------------------------------------------------------
    def _eval_step(self, split: str, batch: dict) -> None:
        pose, logit = self.net(batch["x"])
        mask = batch["inside"] > 0.5
        loss = self.pose_loss(pose, batch) + self.hparams.in_window_weight * F.binary_cross_entropy_with_logits(
            logit, batch["inside"])
        self.log(f"{split}/loss", loss, on_step=False, on_epoch=True, prog_bar=True, batch_size=len(pose))
        acc = self._eval.setdefault(split, [])
        err = ((pose - batch["y"]) * batch["scale"])[mask]
        base = ((0.5 - batch["y"]) * batch["scale"])[mask]
        acc.append((err.cpu().numpy(), base.cpu().numpy(), batch["weather"][mask].cpu().numpy(),
                    torch.sigmoid(logit).cpu().numpy(), batch["inside"].cpu().numpy()))

    def _eval_end(self, split: str) -> dict[str, float]:
        acc = self._eval.pop(split, [])
        if not acc:
            return {}
        err, base, weather, prob, inside = (np.concatenate(a) for a in zip(*acc))
        out = {f"{split}/{k}": v for k, v in error_summary(err).items()}
        out.update({f"{split}/baseline_{k}": v for k, v in error_summary(base).items()})
        for i, w in enumerate(WEATHERS):
            sel = weather == i
            if sel.any():
                s = error_summary(err[sel])
                out[f"{split}/{w}/mean"], out[f"{split}/{w}/score"] = s["mean"], s["score"]
                out[f"{split}/{w}/baseline_mean"] = error_summary(base[sel])["mean"]
        a = auc(prob, inside)
        if np.isfinite(a):
            out[f"{split}/in_window_auc"] = a
        self.log_dict(out)
        return out

    def validation_step(self, batch: dict, batch_idx: int) -> None:
        self._eval_step("val", batch)

    def on_validation_epoch_end(self) -> None:
        self._eval_end("val")

    def test_step(self, batch: dict, batch_idx: int) -> None:
        self._eval_step("test", batch)

    def on_test_epoch_end(self) -> None:
        self._eval_end("test")

    def configure_optimizers(self):
        opt = torch.optim.AdamW(self.parameters(), lr=self.hparams.lr, weight_decay=self.hparams.weight_decay)
        total = int(self.trainer.estimated_stepping_batches) if self.trainer is not None else 1000
        sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=self.hparams.lr, total_steps=max(total, 1),
                                                    pct_start=0.15)
        return {"optimizer": opt, "lr_scheduler": {"scheduler": sched, "interval": "step"}}

    # ---- export (src/tasks/export.py) ---------------------------------------------------
    def onnx_io_names(self) -> tuple[list[str], list[str]]:
        return ["windows"], ["pose", "in_window"]

    def onnx_metadata(self) -> dict:
        g = self.geometry
        return {"model": "lgprnet", "format_version": 1, "input_shape": list(self.example_input_array.shape[1:]),
                "window_frames": int(g["n_window"]), "window_length_m": float(g["length_m"]),
                "array_width_m": float(g["array_width_m"]), "rot_range_rad": float(g["rot_range_rad"]),
                "normalisation": {"scale": float(g["input_scale"]), "offset": 0.0},
                "input_names": ["windows"], "output_names": {"pose": list(POSE_NAMES), "in_window": "probability"},
                "frame_order": "N_W map frames by increasing arc length, then the target"}
