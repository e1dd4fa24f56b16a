"""`evaluate.py benchmark=road_segmentation` end to end on the tiny world with tiny models (thesis Table 3.1,
3.4.2): the JSON of the three splits, the Table 3.1 markdown and the bird's-eye figure (one synthetic test
scan, two fine-tuning steps)."""

import json

import lightning as L
import pytest

from src.learning.road_segmentation.datamodule import LidarDataModule
from src.evaluation.road_segmentation import run_benchmark
from src.learning.road_segmentation.module import RoadNetModule, RoadSVMModule
from tests.helpers.paths import SEMANTICKITTI as REAL


def _ckpt(module, tiny_world, path):
    dm = LidarDataModule(root=str(tiny_world), max_points=2000, limit_train=1, limit_val=1)
    trainer = L.Trainer(max_epochs=1, limit_train_batches=1, limit_val_batches=1, logger=False,
                        enable_checkpointing=False, enable_progress_bar=False, enable_model_summary=False)
    trainer.fit(module, datamodule=dm)
    trainer.save_checkpoint(path)
    return str(path)


def test_benchmark_writes_table_json_and_figure(tiny_world, real_dir, tmp_path):
    ckpts = {
        "svm": _ckpt(RoadSVMModule(), tiny_world, tmp_path / "svm.ckpt"),
        "pointnet": _ckpt(RoadNetModule(arch="pointnet", net={"local_widths": [8], "global_widths": [16],
                                                              "head_widths": [8]}), tiny_world, tmp_path / "pn.ckpt"),
        "sparseconv": _ckpt(RoadNetModule(arch="sparseconv", net={"widths": [4, 8], "voxel_size": 0.6}),
                            tiny_world, tmp_path / "sc.ckpt"),
    }
    benchmark = {
        "name": "road_segmentation", "models": ["svm", "sparseconv", "pointnet"], "data_root": str(tiny_world),
        "runs_dir": str(tmp_path / "runs"), "checkpoints": ckpts, "semantickitti_dir": str(REAL),
        "finetune_scan": "000000", "test_scan": "000001",
        "finetune": {"steps": {"pointnet": 2, "sparseconv": 1}, "lr": {"pointnet": 1e-3, "sparseconv": 1e-3},
                     "max_points": {"pointnet": 2000, "sparseconv": 2000}},
        "limit_test_scans": 1, "threads": 1, "figure_model": None, "output_dir": str(tmp_path / "results")}
    run_benchmark(**benchmark)
    out = json.loads((tmp_path / "results" / "road_segmentation.json").read_text())
    assert set(out) == {"synthetic", "semantickitti_zero_shot", "semantickitti_finetuned"}
    for split in out.values():
        assert set(split) == {"svm", "sparseconv", "pointnet"}
        for m in split.values():
            assert set(m) == {"precision", "recall", "f1", "accuracy", "runtime_s"} and 0 <= m["f1"] <= 1
    assert "Table 3.1" in (tmp_path / "results" / "road_segmentation.md").read_text()
    assert (tmp_path / "results" / "road_segmentation_bev.png").stat().st_size > 10_000


def test_benchmark_reads_only_given_checkpoints(tiny_world, tmp_path):
    """The benchmark trains nothing: a model without a checkpoint, or with a missing file, is an
    error naming what makes it (the evaluate task trains it first, src/tasks/requirements.py)."""
    benchmark = {"name": "road_segmentation", "models": ["svm"], "data_root": str(tiny_world),
                 "runs_dir": str(tmp_path / "runs"), "checkpoints": {"svm": None}, "semantickitti_dir": str(REAL),
                 "finetune_scan": "000000", "test_scan": "000001",
                 "finetune": {"steps": {}, "lr": {}, "max_points": {}}, "limit_test_scans": 1, "threads": 1,
                 "figure_model": None, "output_dir": str(tmp_path / "results")}
    with pytest.raises(ValueError, match="benchmark.checkpoints.svm: not set"):
        run_benchmark(**benchmark)
    with pytest.raises(FileNotFoundError, match="train.py model=svm"):
        run_benchmark(**{**benchmark, "checkpoints": {"svm": str(tmp_path / "none.ckpt")}})
    assert not (tmp_path / "runs" / "road_svm").exists()
