"""`python train.py model=svm` end to end on a tiny lidar world, and one Lightning step of each network
on the same datamodule (thesis 3.4.2: the three models, one data pipeline)."""

import subprocess
import sys

import lightning as L
import torch

from src.learning.road_segmentation.datamodule import LidarDataModule
from src.learning.road_segmentation.module import RoadNetModule, RoadSVMModule
from tests.lidar.conftest import ROOT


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
