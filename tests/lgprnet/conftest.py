"""Fixtures of the LGPRNet tests: the default synthetic GROUNDED dataset (packed) and a tiny exported model."""

from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "data" / "grounded_synth"
PACKED = ROOT / "data" / "cache" / "grounded_packed" / "grounded_synth"
TINY = {"width": 0.0625, "aux_hidden": 8, "dropout": 0.0, "aux_dropout": 0.0, "pairing_shifts": (-1, 0, 1),
        "corr_shifts": (-1.0, -0.5, 0.0, 0.5, 1.0), "corr_stretches": (0.95, 1.0, 1.05), "corr_hidden": 16}


def have_packed() -> bool:
    return (DATA / "runs.csv").exists() and (PACKED / "run_0009" / "manifest.json").exists()


needs_data = pytest.mark.skipif(not have_packed(), reason="default synthetic dataset not packed (run `make train` or `python train.py`)")


@pytest.fixture(scope="session")
def runs():
    from src.data.grounded.reader import parse_runs_csv

    return parse_runs_csv(DATA / "runs.csv")


def tiny_module(seed: int = 0, **geometry):
    import torch

    from src.learning.lgprnet.module import LGPRNetModule
    from src.runtime.lgpr.windows import WindowGeometry

    torch.manual_seed(seed)
    geom = {**WindowGeometry().__dict__, **geometry}
    return LGPRNetModule(geometry=geom, **TINY)


@pytest.fixture(scope="session")
def tiny_onnx(tmp_path_factory):
    """A tiny untrained LGPRNet exported through export_onnx (as export.py does)."""
    from src.learning.onnx_export import export_onnx

    module = tiny_module().eval()
    path = tmp_path_factory.mktemp("onnx") / "lgprnet.onnx"
    inputs, outputs = module.onnx_io_names()
    report = export_onnx(module, module.example_input_array, path, inputs, outputs, metadata=module.onnx_metadata())
    return path, report


def straight_track(n: int = 201, step: float = 0.05, seed: int = 0):
    """A straight map along +x: (frames (n, 11, 369) int8, vehicle poses (n, 3))."""
    rng = np.random.default_rng(seed)
    frames = rng.integers(-100, 100, size=(n, 11, 369), dtype=np.int8)
    poses = np.zeros((n, 3))
    poses[:, 0] = np.arange(n) * step
    return frames, poses
