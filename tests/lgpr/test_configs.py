"""One source for each LGPR tracker and localizer default (ARCHITECTURE.md, "Configuration").

The dataclasses hold the defaults (filled by src.utils.config.from_mapping, unknown keys an error);
configs/benchmark/weather.yaml sets only what the benchmark changes, each with its reason.
"""

from pathlib import Path

import pytest
import yaml

from src.runtime.lgpr.correlation import CorrelationConfig, RunConfig
from src.runtime.lgpr.correlation import split_config as split_correlation_config
from src.runtime.lgpr.fusion import FusionConfig
from src.runtime.lgpr.lgprnet_localizer import LGPRNetConfig, LGPRNetRunConfig, split_config
from src.runtime.lgpr.tracking import TrackerConfig
from src.utils.config import ConfigError

ROOT = Path(__file__).resolve().parents[2]
WEATHER = ROOT / "configs" / "benchmark" / "weather.yaml"


def _lgprnet_keys() -> dict:
    raw = yaml.safe_load(WEATHER.read_text())
    return {k[len("lgprnet_"):]: v for k, v in raw.items()
            if k.startswith("lgprnet_") and k not in ("lgprnet_onnx", "lgprnet_geometry")}


def test_lgprnet_defaults_live_in_the_dataclasses():
    assert LGPRNetConfig().phases == 1 and LGPRNetRunConfig().acquire_m == 0.0  # one window at the coarse pose (5.6.1)
    loc, run = split_config(_lgprnet_keys(), str(WEATHER))
    assert loc.phases == 3 and run.acquire_m == 2.0 and run.gate_m == (0.5, 0.25)  # the benchmark's (ours)
    assert loc.min_probability == LGPRNetConfig().min_probability
    # the tracker values the benchmark does not set are the dataclass's, those of the correlation localizer's run
    assert (run.lost_after_s, run.velocity_window_s) == (RunConfig().lost_after_s, RunConfig().velocity_window_s)
    assert run.fusion == "none" and run.yaw_smoothing == 1.0


def test_unknown_keys_are_errors_naming_the_file():
    with pytest.raises(ConfigError, match=r"weather\.yaml.*unknown key.*\['phase'\].*'phases'"):
        split_config({"phase": 3}, str(WEATHER))
    with pytest.raises(ConfigError, match=r"lgpr_correlation\.yaml.*unknown key.*\['particles'\]"):
        split_correlation_config({"particles": 3})
    with pytest.raises(ConfigError, match="levels\\[0\\].*unknown"):
        CorrelationConfig.from_dict({"levels": [{"name": "x", "particle": 3}]})
    with pytest.raises(ConfigError, match="ekf.*unknown"):
        split_correlation_config({"ekf": {"fix_sd": 0.1}})


def test_correlation_yaml_fills_the_nested_fusion_config():
    loc, run = split_correlation_config({"fusion": "ekf", "ekf": {"fix_std_m": 0.1}, "gate_m": [0.5, 0.25]})
    assert isinstance(run.ekf, FusionConfig) and run.ekf.fix_std_m == 0.1 and run.fusion == "ekf"
    assert run.ekf.process_noise == FusionConfig().process_noise and run.gate_m == (0.5, 0.25)
    assert loc == CorrelationConfig() and isinstance(run, TrackerConfig)
