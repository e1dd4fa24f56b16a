"""End-to-end: train.py trains and checkpoints (and resumes), export.py writes a checked ONNX file
with metadata, and the runtime's OnnxModel loads it and refuses mismatching metadata."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
SEARCH = f"hydra.searchpath=[file://{ROOT / 'tests' / 'configs'}]"


def _run(script, *overrides, tmp):
    cmd = [sys.executable, script, SEARCH, f"paths.log_dir={tmp}/logs", f"paths.cache_dir={tmp}/cache",
           f"hydra.run.dir={tmp}/{Path(script).stem}", *overrides]
    result = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    return result


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("train")
    _run("train.py", "model=toy", "data=toy", "trainer=cpu", "trainer.max_epochs=3", tmp=tmp)
    ckpt = tmp / "train" / "checkpoints" / "last.ckpt"
    assert ckpt.is_file()
    return tmp, ckpt


def test_train_writes_checkpoint_and_csv_log(trained):
    tmp, _ = trained
    metrics = list((tmp / "train" / "csv").rglob("metrics.csv"))
    assert metrics and "val/loss" in metrics[0].read_text().splitlines()[0]


def test_train_keeps_the_latest_and_the_val_selected_checkpoint(tmp_path):
    """last.ckpt is the final epoch (to resume from), best.ckpt the epoch the monitor chose. The
    monitor's mode is flipped to max so that the two differ (the toy's val loss falls), which
    Lightning's own save_last would not show: it rewrites last.ckpt only when the best improves."""
    import csv

    import torch

    _run("train.py", "model=toy", "data=toy", "trainer=cpu", "trainer.max_epochs=3",
         "callbacks.model_checkpoint.mode=max", tmp=tmp_path)
    ckpts = tmp_path / "train" / "checkpoints"
    latest = torch.load(ckpts / "last.ckpt", map_location="cpu", weights_only=False)
    chosen = torch.load(ckpts / "best.ckpt", map_location="cpu", weights_only=False)
    assert latest["epoch"] == 2  # trainer.max_epochs=3
    (metrics,) = (tmp_path / "train" / "csv").rglob("metrics.csv")
    with metrics.open() as f:
        losses = {int(r["epoch"]): float(r["val/loss"]) for r in csv.DictReader(f) if r.get("val/loss")}
    assert sorted(losses) == [0, 1, 2]
    assert chosen["epoch"] == max(losses, key=losses.get) != 2


def test_train_resumes_from_checkpoint(trained, tmp_path):
    _, ckpt = trained
    result = _run("train.py", "model=toy", "data=toy", "trainer=cpu", "trainer.max_epochs=4",
                  f"ckpt_path={ckpt}", "callbacks=none", tmp=tmp_path)
    assert "Restoring states from the checkpoint" in result.stdout + result.stderr


def test_export_and_runtime_model(trained):
    from src.runtime.onnx_model import ModelMetadataError, OnnxModel

    tmp, ckpt = trained
    out = tmp / "toy.onnx"
    _run("export.py", "model=toy", f"ckpt_path={ckpt}", f"output_path={out}", tmp=tmp)
    model = OnnxModel(out, expected={"input_shape": [None, 4]})
    assert model.metadata["config"]["dim"] == 4 and model.metadata["code_version"]
    (y,) = model(np.zeros((5, 4), dtype=np.float32))
    assert y.shape == (5, 1)  # dynamic batch
    with pytest.raises(ModelMetadataError, match="input_shape"):
        OnnxModel(out, expected={"input_shape": [None, 5]})
    with pytest.raises(ModelMetadataError, match="window_frames"):
        OnnxModel(out, expected={"window_frames": 10})


def test_export_rejects_missing_checkpoint(tmp_path):
    cmd = [sys.executable, "export.py", SEARCH, "model=toy", f"ckpt_path={tmp_path}/nope.ckpt",
           f"hydra.run.dir={tmp_path}/run"]
    result = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert result.returncode != 0 and "checkpoint file not found" in result.stderr
