"""Load an exported ONNX model on the car and check its metadata (ARCHITECTURE.md "Data flow").

No torch: onnxruntime only. ``OnnxModel`` refuses a file whose metadata (input shape, window
size, class names, ...) does not match what the caller's config expects, naming the field.
"""

from __future__ import annotations

import json
import subprocess
from functools import lru_cache
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from src.utils.errors import MapliteError

METADATA_PREFIX = "maplite."


class ModelMetadataError(MapliteError, ValueError):
    """The ONNX file's metadata does not match the runtime configuration."""


@lru_cache(maxsize=1)
def code_version() -> str:
    """Package version plus the git commit when run from a checkout."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        base = version("maplite")
    except PackageNotFoundError:
        base = "0+unknown"
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, timeout=5,
            cwd=Path(__file__).resolve().parent,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        commit = ""
    return f"{base}+{commit}" if commit else base


def read_metadata(path: str | Path) -> dict[str, Any]:
    """The maplite metadata of an ONNX file as a dict of decoded JSON values."""
    import onnxruntime as ort

    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    return _decode(session.get_modelmeta().custom_metadata_map)


def _decode(raw: Mapping[str, str]) -> dict[str, Any]:
    return {k[len(METADATA_PREFIX):]: json.loads(v) for k, v in raw.items() if k.startswith(METADATA_PREFIX)}


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        return bool(np.isclose(float(a), float(b), rtol=1e-9, atol=1e-12))
    return a == b


class OnnxModel:
    """An onnxruntime session with the model's metadata, checked against ``expected``.

    Args:
        path: the .onnx file.
        expected: metadata values the runtime config requires (e.g. ``{"window_frames": 10}``);
            a missing or different value raises ModelMetadataError naming the file and field.
        threads: intra-op threads (1 keeps the car's other loops responsive).
    """

    def __init__(self, path: str | Path, expected: Mapping[str, Any] | None = None, threads: int = 1):
        import onnxruntime as ort

        self.path = Path(path)
        if not self.path.is_file():
            raise FileNotFoundError(f"{self.path}: ONNX model file not found")
        options = ort.SessionOptions()
        options.intra_op_num_threads = threads
        try:
            self.session = ort.InferenceSession(str(self.path), options, providers=["CPUExecutionProvider"])
        except Exception as exc:  # onnxruntime raises its own exception types
            raise ModelMetadataError(f"{self.path}: not a loadable ONNX model ({exc})") from exc
        self.metadata = _decode(self.session.get_modelmeta().custom_metadata_map)
        for field, want in (expected or {}).items():
            if field not in self.metadata:
                raise ModelMetadataError(f"{self.path}: metadata field '{field}' missing, expected {want!r}")
            if not _same(self.metadata[field], want):
                raise ModelMetadataError(
                    f"{self.path}: metadata field '{field}' is {self.metadata[field]!r}, config expects {want!r}"
                )
        self.input_names = [i.name for i in self.session.get_inputs()]
        self.output_names = [o.name for o in self.session.get_outputs()]

    def __call__(self, *inputs: np.ndarray) -> list[np.ndarray]:
        feeds = {name: np.ascontiguousarray(x, dtype=np.float32) for name, x in zip(self.input_names, inputs)}
        return self.session.run(self.output_names, feeds)
