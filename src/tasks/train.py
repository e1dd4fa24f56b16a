"""`python train.py model=<name>`: the data step, then Lightning training (SPEC section 5).

1. Data step: make sure the GROUNDED dataset at ``data.root`` exists (generating the synthetic
   default there when it has no runs.csv and ``data.generate_if_missing``), then pack every run's
   per-frame files into memory-mapped arrays under ``data.packed_dir`` (resumable, atomic).
2. Training: instantiate ``data`` (a LightningDataModule), ``model`` (a LightningModule), loggers,
   callbacks and the Trainer from their config groups, fit (resuming from ``ckpt_path``), and
   optionally test. A model config without ``_target_`` has no network yet: the task stops
   after the data step and says so.
3. Estimator fits (no Lightning, no data step): a model config holding ``fit`` (with a
   ``_target_``) is fitted by calling it, e.g. ``model=maplite_prior`` (the MapLite prior,
   src/runtime/maplite2/hdmap/prior.py); its summary is printed.

Returns the value of ``monitor`` (for Hydra sweepers) or None.
"""

from __future__ import annotations

import hydra
from omegaconf import DictConfig, open_dict
from rich.console import Console

from src.tasks.data import pack_grounded
from src.tasks.instantiate import instantiate_group

console = Console()


def _cpu_precision(cfg: DictConfig) -> None:
    """bf16 autocast only where the CPU has bf16 units (src.learning.precision)."""
    import torch

    from src.learning.precision import cpu_has_bf16, resolve_cpu_precision

    if not str(cfg.trainer.get("precision", "")).startswith("bf16"):
        return
    precision, note = resolve_cpu_precision(cfg.trainer.precision, str(cfg.trainer.get("accelerator", "auto")),
                                            torch.cuda.is_available(), cpu_has_bf16())
    if note:
        console.print(f"[yellow]{note}[/yellow]")
        with open_dict(cfg.trainer):
            cfg.trainer.precision = precision


def fit(cfg: DictConfig) -> float | None:
    """Instantiate datamodule, model, loggers, callbacks, trainer; fit and optionally test."""
    import lightning as L

    L.seed_everything(cfg.seed, workers=True)
    _cpu_precision(cfg)
    datamodule = hydra.utils.instantiate(cfg.data, _recursive_=False)
    model = hydra.utils.instantiate(cfg.model, _recursive_=False)
    trainer = hydra.utils.instantiate(
        cfg.trainer, callbacks=instantiate_group(cfg.get("callbacks")), logger=instantiate_group(cfg.get("logger"))
    )
    if cfg.get("train", True):
        trainer.fit(model=model, datamodule=datamodule, ckpt_path=cfg.get("ckpt_path"))
    if cfg.get("test", False):
        best = trainer.checkpoint_callback.best_model_path if trainer.checkpoint_callback else None
        trainer.test(model=model, datamodule=datamodule, ckpt_path=best or None)
    metrics = {k: float(v) for k, v in trainer.callback_metrics.items()}
    console.print(f"[bold]train[/bold]: done; metrics {metrics}")
    value = metrics.get(cfg.get("monitor", ""))
    return value


def fit_estimator(cfg: DictConfig) -> None:
    """Call ``cfg.model.fit`` (an offline estimator fit) and print the summary it returns."""
    summary = hydra.utils.instantiate(cfg.model.fit, _convert_="all")
    name = cfg.model.get("name", "?")
    for key, value in (summary or {}).items():
        if isinstance(value, dict) and value and all(isinstance(v, dict) for v in value.values()):
            for sub, inner in value.items():
                for k, v in inner.items():
                    console.print(f"[bold]train[/bold] {name}: {key}.{sub}.{k}: {v}", soft_wrap=True)
        else:
            console.print(f"[bold]train[/bold] {name}: {key} = {value}", soft_wrap=True)


def run(cfg: DictConfig) -> float | None:
    if "fit" in cfg.model and "_target_" in cfg.model.fit:
        fit_estimator(cfg)
        return None
    if cfg.get("data_only", False) or ("root" in cfg.data and "_target_" not in cfg.data):
        pack_grounded(cfg)
    if cfg.get("data_only", False):
        return None
    if "_target_" not in cfg.model:
        console.print(
            f"[yellow]model '{cfg.model.get('name', '?')}' has no network in this version (LGPRNet lands with "
            "issue #3); stopping after the data step.[/yellow]"
        )
        return None
    return fit(cfg)
