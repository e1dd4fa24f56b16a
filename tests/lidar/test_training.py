"""`python train.py model=svm` end to end on a tiny lidar world, and one Lightning step of each network
on the same datamodule (thesis 3.4.2: the three models, one data pipeline)."""

import subprocess
import sys

import lightning as L
import pytest
import torch

from src.learning.road_segmentation.datamodule import LidarDataModule
from src.learning.road_segmentation.module import RoadNetModule, RoadSVMModule
from tests.helpers.paths import ROOT


@pytest.mark.slow
def test_train_py_model_svm(tiny_world, tmp_path):
    cmd = [sys.executable, "train.py", "model=svm", "trainer=cpu", f"data.root={tiny_world}",
           f"paths.log_dir={tmp_path}/logs", f"hydra.run.dir={tmp_path}/run"]
    result = subprocess.run(cmd, check=False, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    assert "val/f1" in result.stdout
    ckpt = tmp_path / "run" / "checkpoints" / "best.ckpt"
    # fitted in closed form, with no optimiser step: both checkpoints are still written
    assert ckpt.is_file() and ckpt.with_name("last.ckpt").is_file()
    model = RoadSVMModule.load_from_checkpoint(str(ckpt), map_location="cpu")
    assert bool(model.fitted) and model.net.weight.abs().sum() > 0


def _fit_one_step(module, tiny_world):
    dm = LidarDataModule(root=str(tiny_world), max_points=2000, limit_train=1, limit_val=1)
    trainer = L.Trainer(max_epochs=1, limit_train_batches=1, limit_val_batches=1, logger=False,
                        enable_checkpointing=False, enable_progress_bar=False, enable_model_summary=False)
    before = [p.detach().clone() for p in module.parameters()]
    trainer.fit(module, datamodule=dm)
    assert "val/f1" in trainer.callback_metrics
    assert any(not torch.equal(a, b) for a, b in zip(before, module.parameters()))


def test_pointnet_trains_on_the_datamodule(tiny_world):
    _fit_one_step(RoadNetModule(arch="pointnet", net={"local_widths": [8], "global_widths": [16],
                                                      "head_widths": [8]}), tiny_world)


def test_sparseconv_trains_on_the_datamodule(tiny_world):
    _fit_one_step(RoadNetModule(arch="sparseconv", net={"widths": [4, 8], "voxel_size": 0.6}), tiny_world)


def test_missing_world_is_reported_and_written_by_the_train_task(tmp_path, monkeypatch):
    """The datamodule only reads the lidar world and names the command that writes it; the train
    task's data step runs `simulate.py world=lidar` there first, when data.generate_if_missing."""
    from omegaconf import OmegaConf

    from src.tasks.requirements import datamodule_config, training_data

    root = tmp_path / "none"
    with pytest.raises(FileNotFoundError, match=f"{root}/split.csv: no lidar world; run `python simulate.py "
                                                f"world=lidar world.root={root}`"):
        LidarDataModule(root=str(root)).prepare_data()
    with pytest.raises(ValueError, match="data.root"):
        LidarDataModule()
    assert LidarDataModule(source="semantickitti").hparams.semantickitti_dir.endswith("real/lidar_semantickitti")
    calls = []
    monkeypatch.setattr("src.tasks.simulate.run", calls.append)
    data = {"_target_": "src.learning.road_segmentation.datamodule.LidarDataModule", "root": str(root),
            "source": "synthetic", "generate_if_missing": True}
    training_data(OmegaConf.create({"data": data}))
    assert len(calls) == 1 and calls[0].world._target_ == "src.sim.lidar.dataset.generate_dataset"
    assert calls[0].world.root == str(root) and calls[0].world.seed == 0      # the world of `simulate.py world=lidar`
    for other in ({"generate_if_missing": False}, {"source": "semantickitti"}):
        training_data(OmegaConf.create({"data": {**data, **other}}))
    assert len(calls) == 1
    assert "generate_if_missing" not in datamodule_config(OmegaConf.create(data))   # the data step's key only
