"""`python evaluate.py benchmark=weather` on a tiny subset of the default synthetic test route.

One clear and one rain target run of route 5, every 3rd frame, first 90 localized frames: the
JSON has the Table 5.1 shape, every number is finite, the correlation localizer tracks the clear
run closely, and without an LGPRNet ONNX file the JSON says ``"lgprnet": null`` with a reason.
"""

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from tests.helpers.paths import ROOT, default_data_marks

KEYS = {"mean", "lateral", "longitudinal", "yaw_rmse", "score", "fix_rate", "n"}

pytestmark = default_data_marks("run_0011", "run_0023")   # starts evaluate.py on the packed default dataset


def _run(tmp_path: Path, *overrides: str) -> dict:
    cmd = [sys.executable, "evaluate.py", "benchmark=weather", "benchmark.run_ids=[11,23]", "benchmark.every=3",
           "benchmark.max_frames=90", f"benchmark.output_dir={tmp_path}", f"hydra.run.dir={tmp_path / 'hydra'}",
           *overrides]
    p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=120, check=False)
    assert p.returncode == 0, p.stderr[-3000:]
    return json.loads((tmp_path / "weather.json").read_text())


def _check_method(block: dict) -> None:
    assert set(block) == {"clear", "rain"}
    for m in block.values():
        assert KEYS <= set(m)
        assert m["n"] == 90
        assert all(math.isfinite(m[k]) for k in KEYS)
        assert 0.0 <= m["fix_rate"] <= 1.0


def test_correlation_only_without_onnx(tmp_path):
    res = _run(tmp_path, "benchmark.lgprnet_onnx=null", "benchmark.plots=false")
    assert res["lgprnet"] is None and "lgprnet_onnx" in res["lgprnet_reason"]
    _check_method(res["correlation"])
    clear = res["correlation"]["clear"]
    assert clear["fix_rate"] > 0.9 and clear["mean"] < 0.2  # tracks the clear run on its clear map
    assert "not evaluated" in (tmp_path / "weather_table.md").read_text()
    assert res["settings"]["fusion"] == {"correlation": "none", "lgprnet": "none"}  # Table 5.1 scores the fixes


def test_fixes_through_the_dual_ekf(tmp_path):
    """benchmark.fusion=ekf: both localizers' fixes go through the dual EKF of 5.4.3 on each target
    run's wheel encoders and IMU (read from the GROUNDED dataset)."""
    plain = _run(tmp_path / "plain", "benchmark.plots=false")
    res = _run(tmp_path / "ekf", "benchmark.fusion=ekf", "benchmark.plots=false")
    assert res["settings"]["fusion"] == {"correlation": "ekf", "lgprnet": "ekf"}
    _check_method(res["correlation"])
    clear, rain = res["correlation"]["clear"], res["correlation"]["rain"]
    assert clear["fix_rate"] > 0.9 and clear["mean"] < 0.2
    assert clear["yaw_rmse"] < plain["correlation"]["clear"]["yaw_rmse"]  # the IMU's heading
    assert rain["mean"] != plain["correlation"]["rain"]["mean"]


@pytest.fixture
def tiny_lgprnet_onnx(tmp_path):
    """A tiny untrained LGPRNet exported as export.py does: exercises the pipeline, not accuracy."""
    from src.learning.onnx_export import export_onnx
    from tests.helpers.lgprnet import tiny_module

    module = tiny_module().eval()
    path = tmp_path / "lgprnet.onnx"
    export_onnx(module, module.example_input_array, path, *module.onnx_io_names(), metadata=module.onnx_metadata())
    return path


def test_both_methods_with_figures(tmp_path, tiny_lgprnet_onnx):
    res = _run(tmp_path, f"benchmark.lgprnet_onnx={tiny_lgprnet_onnx}", "benchmark.lgprnet_min_probability=0.0")
    _check_method(res["correlation"])
    _check_method(res["lgprnet"])
    for name in ("weather.json", "weather_table.md", "weather_correlation_hist.png", "weather_trajectories.png"):
        assert (tmp_path / name).stat().st_size > 0
