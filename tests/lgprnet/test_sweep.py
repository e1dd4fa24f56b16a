"""`python train.py -m hparams_search=lgprnet_optuna`: two tiny Optuna trials through Hydra's sweeper."""

import subprocess
import sys

import pytest
import yaml

from tests.helpers.paths import ROOT, needs_default_data

pytest.importorskip("hydra_plugins.hydra_optuna_sweeper")


@needs_default_data
def test_optuna_sweep_two_tiny_trials(tmp_path):
    cmd = [sys.executable, "train.py", "-m", "hparams_search=lgprnet_optuna",
           "hydra.sweeper.n_trials=2", "hydra.sweeper.sampler.n_startup_trials=2",
           "model.aux_hidden=8", "model.stem_width=0.0625", "data.batch_size=4", "data.train_batches=2",
           "data.val_batches=1", "trainer.max_epochs=1", "callbacks=none", f"paths.log_dir={tmp_path}"]
    result = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=240, check=False)
    assert result.returncode == 0, result.stderr[-3000:]
    found = list(tmp_path.glob("train/multiruns/*/optimization_results.yaml"))
    assert len(found) == 1, result.stdout[-2000:]
    doc = yaml.safe_load(found[0].read_text())
    assert doc["name"] == "optuna" and isinstance(doc["best_value"], float)
    assert len(list(found[0].parent.glob("[01]/.hydra"))) == 2
