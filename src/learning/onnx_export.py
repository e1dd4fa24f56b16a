"""Export a torch model to ONNX with metadata and check onnxruntime against torch (ARCHITECTURE.md "Data flow").

The metadata (input shape, normalisation, window size, class names, code version, config) is
stored as ONNX ``metadata_props`` with JSON values; ``src.runtime.onnx_model`` reads it back on
the car and refuses a model whose metadata does not match its config. Uses the legacy
TorchScript exporter (``dynamo=False``), which needs no extra package.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import onnx
import onnxruntime as ort
import torch

from src.runtime.onnx_model import METADATA_PREFIX, code_version


@dataclass(frozen=True)
class ExportReport:
    path: str
    max_abs_diff: float
    batch_sizes: tuple[int, ...]
    metadata: dict


def _as_tuple(x) -> tuple:
    return tuple(x) if isinstance(x, (tuple, list)) else (x,)


def export_onnx(
    model: torch.nn.Module,
    example_inputs: torch.Tensor | Sequence[torch.Tensor],
    path: str | Path,
    input_names: Sequence[str],
    output_names: Sequence[str],
    metadata: dict[str, Any] | None = None,
    opset: int = 17,
    atol: float = 1e-4,
    check_batch_sizes: Sequence[int] = (1, 3),
    seed: int = 0,
) -> ExportReport:
    """Write ``model`` to ``path`` as ONNX with a dynamic batch axis and JSON metadata.

    After writing, runs onnxruntime and torch on random inputs (shaped like ``example_inputs``
    with each batch size in ``check_batch_sizes``) and raises ``RuntimeError`` if any output
    differs by more than ``atol``. Nothing is left at ``path`` if the check fails.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    model = model.eval().cpu()
    examples = tuple(t.detach().cpu().float() for t in _as_tuple(example_inputs))
    dynamic_axes = {name: {0: "batch"} for name in (*input_names, *output_names)}
    tmp = path.with_suffix(f"{path.suffix}.{os.getpid()}.tmp")   # per process: concurrent exports of one path
    with torch.no_grad():
        torch.onnx.export(
            model, examples, str(tmp), input_names=list(input_names), output_names=list(output_names),
            dynamic_axes=dynamic_axes, opset_version=opset, dynamo=False,
        )
    proto = onnx.load(str(tmp))
    meta = {"code_version": code_version(), **(metadata or {})}
    for key, value in meta.items():
        entry = proto.metadata_props.add()
        entry.key, entry.value = METADATA_PREFIX + key, json.dumps(value)
    onnx.checker.check_model(proto)
    onnx.save(proto, str(tmp))

    session = ort.InferenceSession(str(tmp), providers=["CPUExecutionProvider"])
    generator = torch.Generator().manual_seed(seed)
    worst = 0.0
    for batch in check_batch_sizes:
        inputs = [torch.randn((batch, *t.shape[1:]), generator=generator) for t in examples]
        with torch.no_grad():
            expected = [o.numpy() for o in _as_tuple(model(*inputs))]
        got = session.run(list(output_names), {n: t.numpy() for n, t in zip(input_names, inputs)})
        for e, g in zip(expected, got):
            worst = max(worst, float(np.max(np.abs(e - g))) if e.size else 0.0)
    if worst > atol:
        tmp.unlink(missing_ok=True)
        raise RuntimeError(f"{path}: onnxruntime differs from torch by {worst:.3g} > {atol:g}; not exported")
    tmp.replace(path)
    return ExportReport(str(path), worst, tuple(check_batch_sizes), meta)
