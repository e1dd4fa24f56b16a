"""`python export.py model=<name> ckpt_path=...`: Lightning checkpoint -> ONNX with metadata
(ARCHITECTURE.md, "Data flow").

The LightningModule named by ``model._target_`` provides ``example_input_array`` and may provide
``onnx_io_names() -> (inputs, outputs)`` and ``onnx_metadata() -> dict``; the model's config is
always stored. The export fails (and writes nothing) if onnxruntime and torch disagree by more
than ``atol`` on random inputs.
"""

from __future__ import annotations

from pathlib import Path

import hydra
from omegaconf import DictConfig, OmegaConf
from rich.console import Console


def run(cfg: DictConfig) -> str:
    from src.learning.onnx_export import export_onnx

    console = Console()
    if "_target_" not in cfg.model:
        raise ValueError(f"model '{cfg.model.get('name', '?')}': config has no _target_; nothing to export")
    ckpt = Path(str(cfg.ckpt_path))
    if not ckpt.is_file():
        raise FileNotFoundError(f"ckpt_path={ckpt}: checkpoint file not found")
    model_cls = hydra.utils.get_class(cfg.model._target_)
    model = model_cls.load_from_checkpoint(str(ckpt), map_location="cpu")
    example = getattr(model, "example_input_array", None)
    if example is None:
        raise ValueError(f"{model_cls.__name__} defines no example_input_array; cannot trace it for ONNX")
    inputs, outputs = model.onnx_io_names() if hasattr(model, "onnx_io_names") else (["input"], ["output"])
    metadata = model.onnx_metadata() if hasattr(model, "onnx_metadata") else {}
    metadata["config"] = OmegaConf.to_container(cfg.model, resolve=True)
    out = Path(cfg.output_path) if cfg.output_path else ckpt.with_suffix(".onnx")
    report = export_onnx(model, example, out, inputs, outputs, metadata=metadata, opset=cfg.opset, atol=cfg.atol)
    console.print(f"[bold]export[/bold]: {report.path} (onnxruntime vs torch max |diff| {report.max_abs_diff:.2e})")
    return report.path
