"""Load an exported ONNX model on the car and check its metadata and graph (ARCHITECTURE.md "Data flow",
"Errors and safety").

No torch: onnxruntime only. ``OnnxModel`` refuses, with ``ModelMetadataError`` naming the model
file and the field or tensor:

- a file that is missing or not a loadable ONNX model;
- metadata (input shape, window size, class names, ...) that does not match what the caller's
  config expects (``expected``);
- a graph whose real inputs and outputs do not have the form the runtime will call it with
  (``inputs`` / ``outputs``: ``TensorSpec`` per tensor: name, rank, element type, fixed sizes, and
  the axes the runtime varies, such as a batch of several windows). Without this check such a
  model loads and then fails inside onnxruntime on the first frame (``InvalidArgument``), or, with
  swapped or reshaped outputs, decodes garbage.

``metadata_number`` / ``metadata_array`` read normalisation and threshold fields and refuse a
missing, non-finite or (where it must be) non-positive value.
"""

from __future__ import annotations

import json
import subprocess
from functools import lru_cache
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from src.utils.errors import MapliteError

METADATA_PREFIX = "maplite."


class ModelMetadataError(MapliteError, ValueError):
    """The ONNX file's metadata or graph does not match the runtime configuration."""


class ModelFileError(ModelMetadataError, FileNotFoundError):
    """The ONNX model file does not exist (also a FileNotFoundError for callers that catch that)."""


#: a ``TensorSpec`` axis the runtime feeds with varying sizes: the graph must leave it symbolic
DYNAMIC = "dynamic"
FLOAT = "tensor(float)"
_MISSING = object()


@dataclass(frozen=True)
class TensorSpec:
    """The form the runtime needs of one graph input or output.

    ``name``: the tensor's name (outputs are then looked up by name), or None (by ``index``).
    ``shapes``: accepted shapes (alternatives); per axis an int (the graph's size must be that or
    symbolic), None (any), or ``DYNAMIC`` (the graph must not fix it: the runtime varies it).
    ``dtypes``: accepted onnxruntime element types ("tensor(float)": the runtime feeds float32).
    ``use``: what the runtime does with it, for the message.
    """

    name: str | None
    shapes: tuple
    dtypes: tuple = (FLOAT,)
    use: str = ""
    index: int = 0

    def form(self) -> str:
        dims = lambda shape: "[" + ", ".join("N" if d is DYNAMIC else "*" if d is None else str(d) for d in shape) + "]"
        shapes = " or ".join(dims(s) for s in self.shapes)
        return f"{'/'.join(self.dtypes)} {shapes}" + (f" ({self.use})" if self.use else "")

    def problem(self, arg) -> str | None:
        """Why the graph's ``arg`` (an onnxruntime NodeArg) does not fit, or None."""
        if arg.type not in self.dtypes:
            return f"has element type {arg.type}"
        shape = arg.shape
        if not isinstance(shape, (list, tuple)):
            return f"has no tensor shape ({shape!r})"
        first = None
        for want in self.shapes:
            if len(want) != len(shape):
                continue
            bad = [(k, w, g) for k, (w, g) in enumerate(zip(want, shape)) if not _fits(w, g)]
            if not bad:
                return None
            first = first or bad[0]
        if first is None:
            return f"has rank {len(shape)} (shape {list(shape)})"
        k, w, g = first
        if w is DYNAMIC:
            return f"fixes axis {k} to {g} (shape {list(shape)}), but the runtime feeds varying sizes there"
        return f"has size {g} on axis {k} (shape {list(shape)}), not {w}"


def _fits(want, got) -> bool:
    if want is None:
        return True
    if isinstance(got, int):  # a fixed size: must be the runtime's
        return want is not DYNAMIC and got == want
    return True  # symbolic (a name or None): any size at run time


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

    if not Path(path).is_file():
        raise ModelFileError(f"{path}: ONNX model file not found")
    try:
        session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    except Exception as exc:  # onnxruntime raises its own exception types
        raise ModelMetadataError(f"{path}: not a loadable ONNX model ({exc})") from exc
    try:
        return _decode(session.get_modelmeta().custom_metadata_map)
    except ValueError as exc:  # json.JSONDecodeError
        raise ModelMetadataError(f"{path}: metadata is not valid JSON ({exc})") from exc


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
        inputs: the graph's inputs, in order, as the runtime feeds them (``TensorSpec``); None: unchecked.
        outputs: the outputs the runtime reads; those named are looked up by name, the others by
            ``index`` (negative from the end). ``__call__`` then returns them in this order.
            None: every output, in graph order, unchecked.
    """

    def __init__(self, path: str | Path, expected: Mapping[str, Any] | None = None, threads: int = 1,
                 inputs: Sequence[TensorSpec] | None = None, outputs: Sequence[TensorSpec] | None = None):
        import onnxruntime as ort

        self.path = Path(path)
        if not self.path.is_file():
            raise ModelFileError(f"{self.path}: ONNX model file not found"
                                 + (" (a directory)" if self.path.is_dir() else ""))
        options = ort.SessionOptions()
        options.intra_op_num_threads = threads
        try:
            self.session = ort.InferenceSession(str(self.path), options, providers=["CPUExecutionProvider"])
        except Exception as exc:  # onnxruntime raises its own exception types
            raise ModelMetadataError(f"{self.path}: not a loadable ONNX model ({exc})") from exc
        try:
            self.metadata = _decode(self.session.get_modelmeta().custom_metadata_map)
        except ValueError as exc:  # json.JSONDecodeError
            raise ModelMetadataError(f"{self.path}: metadata is not valid JSON ({exc}); "
                                     f"expected the '{METADATA_PREFIX}*' fields export_onnx writes") from exc
        for field, want in (expected or {}).items():
            if field not in self.metadata:
                raise ModelMetadataError(f"{self.path}: metadata field '{field}' missing, expected {want!r}")
            if not _same(self.metadata[field], want):
                raise ModelMetadataError(
                    f"{self.path}: metadata field '{field}' is {self.metadata[field]!r}, config expects {want!r}"
                )
        self.input_names = [i.name for i in self.session.get_inputs()]
        self.output_names = [o.name for o in self.session.get_outputs()]
        if inputs is not None:
            self.check_inputs(inputs)
        if outputs is not None:
            self.check_outputs(outputs)

    # -- graph checks ------------------------------------------------------------------------------
    def _refuse(self, kind: str, name: str, problem: str, spec: TensorSpec) -> ModelMetadataError:
        return ModelMetadataError(f"{self.path}: graph {kind} '{name}' {problem}; the runtime expects {spec.form()}")

    def check_inputs(self, specs: Sequence[TensorSpec]) -> None:
        """Refuse a graph whose inputs are not, in order, ``specs`` (ModelMetadataError)."""
        specs = list(specs)
        args = self.session.get_inputs()
        if len(args) != len(specs):
            raise ModelMetadataError(
                f"{self.path}: graph has {len(args)} inputs {[a.name for a in args]}; the runtime feeds "
                f"{len(specs)}: " + ", ".join(f"'{s.name or i}' {s.form()}" for i, s in enumerate(specs)))
        for arg, spec in zip(args, specs):
            if spec.name is not None and arg.name != spec.name:
                raise self._refuse("input", arg.name, f"is not named '{spec.name}'", spec)
            problem = spec.problem(arg)
            if problem:
                raise self._refuse("input", arg.name, problem, spec)

    def check_outputs(self, specs: Sequence[TensorSpec]) -> list[str]:
        """Find the outputs of ``specs`` (by name, else by index), refuse a misfit (ModelMetadataError),
        and make ``__call__`` return those outputs in the order of ``specs``."""
        args = self.session.get_outputs()
        by_name = {a.name: a for a in args}
        names = []
        for spec in specs:
            if spec.name is not None:
                arg = by_name.get(spec.name)
                if arg is None:
                    raise ModelMetadataError(f"{self.path}: graph has no output '{spec.name}' (outputs "
                                             f"{[a.name for a in args]}); the runtime expects {spec.form()}")
            else:
                if not -len(args) <= spec.index < len(args):
                    raise ModelMetadataError(f"{self.path}: graph has {len(args)} outputs; the runtime reads "
                                             f"output {spec.index}: {spec.form()}")
                arg = args[spec.index]
            problem = spec.problem(arg)
            if problem:
                raise self._refuse("output", arg.name, problem, spec)
            names.append(arg.name)
        self.output_names = names
        return names

    def input_shape(self, i: int = 0) -> list:
        """The graph's shape of input ``i``: ints where fixed, None where symbolic."""
        return [d if isinstance(d, int) else None for d in self.session.get_inputs()[i].shape]

    # -- metadata ----------------------------------------------------------------------------------
    def metadata_value(self, field: str, default: Any = _MISSING, expected: str = "") -> Any:
        """A metadata field; missing without a ``default`` -> ModelMetadataError naming the field."""
        if field in self.metadata:
            return self.metadata[field]
        if default is _MISSING:
            raise ModelMetadataError(f"{self.path}: metadata field '{field}' missing"
                                     + (f"; expected {expected}" if expected else ""))
        return default

    def metadata_array(self, field: str, n: int | None = None, positive: bool = False,
                       default: Any = _MISSING) -> np.ndarray:
        """A metadata field as a float64 array of ``n`` finite numbers (> 0 when ``positive``)."""
        form = (f"{n} " if n is not None else "") + ("finite numbers > 0" if positive else "finite numbers")
        raw = self.metadata_value(field, default, form)
        try:
            a = np.asarray(raw, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            raise ModelMetadataError(f"{self.path}: metadata field '{field}' is {raw!r}; expected {form}") from None
        if (n is not None and a.size != n) or not np.isfinite(a).all() or (positive and not (a > 0).all()):
            raise ModelMetadataError(f"{self.path}: metadata field '{field}' is {raw!r}; expected {form}")
        return a

    def metadata_number(self, field: str, default: Any = _MISSING, positive: bool = False) -> float:
        """A metadata field as one finite number (> 0 when ``positive``)."""
        return float(self.metadata_array(field, 1, positive, default)[0])

    def __call__(self, *inputs: np.ndarray) -> list[np.ndarray]:
        feeds = {name: np.ascontiguousarray(x, dtype=np.float32) for name, x in zip(self.input_names, inputs)}
        return self.session.run(self.output_names, feeds)
