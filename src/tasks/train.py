"""`python train.py model=<name>`: the data step, then Lightning training (ARCHITECTURE.md, "Data flow").

1. Data step (src/tasks/requirements.py ``training_data``): write what the configured datamodule
   reads and is missing. LGPRNet windows: the GROUNDED dataset at ``data.root`` (the synthetic
   default generated there when it has no runs.csv and ``data.generate_if_missing``), every run's
   per-frame files packed into memory-mapped arrays under ``data.packed_dir`` (resumable, atomic).
   BEV segmenter: the BEV world at ``data.root`` (``simulate.py world=${data.world}``); road
   segmenters: the lidar world (``simulate.py world=lidar``). ``data_only=true`` runs the GROUNDED
   data step alone and stops.
2. Training: instantiate ``data`` (a LightningDataModule; ``data.generate_if_missing`` is the data
   step's, not passed on), ``model`` (a LightningModule), loggers,
   callbacks and the Trainer from their config groups, fit (resuming from ``ckpt_path``), and
   optionally test.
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
from src.tasks.requirements import datamodule_config, training_data

console = Console()


def _cpu_precision(cfg: DictConfig) -> None:
    """bf16 autocast only where the CPU has bf16 units (src.learning.precision)."""
    import torch

    from src.learning.precision import cpu_has_bf16, resolve_cpu_precision

    if not str(cfg.trainer.precision).startswith("bf16"):
        return
    precision, note = resolve_cpu_precision(cfg.trainer.precision, str(cfg.trainer.accelerator),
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
    datamodule = hydra.utils.instantiate(datamodule_config(cfg.data), _recursive_=False)
    model = hydra.utils.instantiate(cfg.model, _recursive_=False)
    trainer = hydra.utils.instantiate(
        cfg.trainer, callbacks=instantiate_group(cfg.callbacks), logger=instantiate_group(cfg.logger)
    )
    if cfg.train:
        trainer.fit(model=model, datamodule=datamodule, ckpt_path=cfg.ckpt_path)
    if cfg.test:
        best = trainer.checkpoint_callback.best_model_path if trainer.checkpoint_callback else None
        trainer.test(model=model, datamodule=datamodule, ckpt_path=best or None)
    metrics = {k: float(v) for k, v in trainer.callback_metrics.items()}
    console.print(f"[bold]train[/bold]: done; metrics {metrics}")
    value = metrics.get(cfg.monitor)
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
    if cfg.data_only:
        pack_grounded(cfg)
        return None
    if "_target_" not in cfg.model:
        raise ValueError(f"model '{cfg.model.get('name', '?')}': config has neither _target_ (a LightningModule) "
                         "nor fit._target_ (an estimator fit)")
    if "_target_" not in cfg.data:
        raise ValueError("data: config has no _target_ naming a LightningDataModule")
    training_data(cfg)
    return fit(cfg)
