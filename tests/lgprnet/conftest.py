"""Fixtures of the LGPRNet tests: the default synthetic GROUNDED dataset's runs and a tiny exported
model (tests/helpers/lgprnet.py builds it)."""

import pytest

from tests.helpers.lgprnet import tiny_module
from tests.helpers.paths import GROUNDED


@pytest.fixture(scope="session")
def runs():
    """The default dataset's runs (reads data/: only for tests marked needs_default_data)."""
    from src.data.grounded.reader import parse_runs_csv

    return parse_runs_csv(GROUNDED / "runs.csv")


@pytest.fixture(scope="session")
def tiny_onnx(tmp_path_factory):
    """A tiny untrained LGPRNet exported through export_onnx (as export.py does)."""
    from src.learning.onnx_export import export_onnx

    module = tiny_module().eval()
    path = tmp_path_factory.mktemp("onnx") / "lgprnet.onnx"
    inputs, outputs = module.onnx_io_names()
    report = export_onnx(module, module.example_input_array, path, inputs, outputs, metadata=module.onnx_metadata())
    return path, report
