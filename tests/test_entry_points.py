"""End-to-end: train.py trains and checkpoints (and resumes), export.py writes a checked ONNX file
with metadata, and the runtime's OnnxModel loads it and refuses mismatching metadata."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.slow      # every test here starts an entry point (or sits beside ones that do)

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


@pytest.mark.parametrize("model, names", [("lgprnet", "python train.py data_only=true"),
                                          ("bev_deeplab", "python simulate.py world=bev_osm"),
                                          ("svm", "python simulate.py world=lidar")])
def test_datamodules_take_their_config_and_only_read_their_data(tmp_path, model, names):
    """A data config less the data step's keys (src.tasks.requirements.DATA_STEP_KEYS) is exactly
    the datamodule's arguments (a misspelt key fails); the datamodule writes nothing: without its
    data it names the command that writes them."""
    import hydra
    from hydra import compose, initialize_config_dir

    from src.tasks.entry import CONFIG_DIR
    from src.tasks.requirements import datamodule_config

    with initialize_config_dir(version_base="1.3", config_dir=CONFIG_DIR):
        cfg = compose("train", overrides=[f"model={model}", f"data.root={tmp_path}/none",
                                          f"data.packed_dir={tmp_path}/packed"] if model == "lgprnet" else
                      [f"model={model}", f"data.root={tmp_path}/none"])
    assert cfg.data.generate_if_missing
    data = datamodule_config(cfg.data)
    dm = hydra.utils.instantiate(data, _recursive_=False)
    with pytest.raises(FileNotFoundError, match=names):
        dm.prepare_data()
    assert not (tmp_path / "none").exists()
    with pytest.raises(Exception, match="not_a_key"):
        hydra.utils.instantiate({**data, "not_a_key": 1}, _recursive_=False)


def test_simulate_fits_the_prior_a_world_reads_first(tmp_path, monkeypatch):
    """world=bev_osm draws its OSM HD maps from the MapLite prior (osm_maps.prior): the simulate
    task makes sure that file exists before the generator runs; other worlds read no prior."""
    from src.tasks import requirements
    from src.tasks.entry import compose_task_config

    fitted = []
    monkeypatch.setattr(requirements, "ensure_prior", fitted.append)
    requirements.world_inputs(compose_task_config("simulate", ["world=bev_osm",
                                                               f"world.osm_maps.prior={tmp_path}/p.json"]).world)
    requirements.world_inputs(compose_task_config("simulate", ["world=lgpr"]).world)
    assert fitted == [f"{tmp_path}/p.json"]
