"""The MapLite Hydra configs compose, name real targets, and drive the world for a few seconds."""

import json
import os
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from src.runtime.maplite.stack import StackParams
from src.runtime.control.speed_control import SpeedLimits
from src.runtime.maplite.planning.variational_planner import VariationalParams
from tests.helpers.paths import REAL_DATA as REAL

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def _compose(name, overrides):
    os.environ.setdefault("MAPLITE_ROOT", str(CONFIGS.parent))
    with initialize_config_dir(version_base="1.3", config_dir=str(CONFIGS)):
        return compose(config_name=name, overrides=overrides)


def test_stack_yaml_holds_thesis_defaults():
    stack = OmegaConf.to_container(OmegaConf.load(CONFIGS / "maplite" / "stack.yaml"))
    p = StackParams.from_dict(stack)
    assert p.lookahead == 8.0 and p.alpha == 0.1                         # 3.4.1, 5.5.2
    assert p.reg.r_w == 3.0 and p.var.w_q == VariationalParams().w_q == (8.0, 0.2, 0.5)
    assert isinstance(p.speed, SpeedLimits) and p.speed.v_max == 8.0


def test_world_and_benchmark_compose_and_simulate_briefly(tmp_path):
    world = _compose("simulate", ["world=maplite"]).world
    bench = _compose("evaluate", ["benchmark=maplite"]).benchmark
    assert world._target_ == "src.sim.maplite.generate.simulate_world"
    assert bench.name == "maplite" and bench._target_ == "src.evaluation.maplite.run_benchmark"
    assert bench.random_km == 16.0 and bench.stack.lookahead == 8.0
    from src.sim.maplite.generate import simulate_world

    cfg = OmegaConf.to_container(world, resolve=False)
    cfg.pop("_target_"), cfg.pop("_convert_")
    cfg["scenario"]["map"] = str(REAL / "sd_maps" / "planet_10.068_48.135_10.071_48.137.osm")
    cfg.update(root=str(tmp_path), seed=0, km=0.05, max_time=4.0, min_goal_distance=50.0)
    summary = simulate_world(**cfg)
    assert summary["interventions"] == 0 and summary["faults"] == 0
    assert json.loads((tmp_path / "maplite_sim.json").read_text())["km"] == pytest.approx(summary["km"])
    assert (tmp_path / "maplite_sim.png").stat().st_size > 1000
