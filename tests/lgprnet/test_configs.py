"""Hydra configs of LGPRNet compose as documented (thesis 5.6.3; ARCHITECTURE.md)."""

from hydra import compose, initialize_config_dir

from tests.helpers.hydra import CONFIGS


def test_model_lgprnet_selects_window_data():
    with initialize_config_dir(config_dir=str(CONFIGS), version_base="1.3"):
        cfg = compose("train", overrides=["model=lgprnet"])
    assert cfg.model._target_ == "src.learning.lgprnet.module.LGPRNetModule"
    assert cfg.data._target_ == "src.learning.lgprnet.datamodule.LGPRWindowDataModule"
    assert cfg.data.root.endswith("grounded_synth") and cfg.data.geometry.n_window == 9
    assert cfg.model.geometry.length_m == 3.5 and list(cfg.model.loss_weights) == [0.5, 0.25, 0.25]


def test_full_experiment_is_thesis_sized_with_amp():
    with initialize_config_dir(config_dir=str(CONFIGS), version_base="1.3"):
        cfg = compose("train", overrides=["experiment=lgprnet_full"])
    assert cfg.model.width == 1.0 and cfg.trainer.precision == "16-mixed" and cfg.data.train_batches > 1000


def test_export_and_sweep_compose():
    with initialize_config_dir(config_dir=str(CONFIGS), version_base="1.3"):
        cfg = compose("export", overrides=["model=lgprnet", "ckpt_path=x.ckpt"])
        assert cfg.model._target_.endswith("LGPRNetModule")
        cfg = compose("train", overrides=["hparams_search=lgprnet_optuna"], return_hydra_config=True)
        assert "OptunaSweeper" in cfg.hydra.sweeper._target_ and "model.lr" in cfg.hydra.sweeper.params
