"""The benchmark configs and the evaluate task's dispatch (ARCHITECTURE.md, "Configuration", "Layers").

Every ``configs/benchmark/*.yaml`` composes, names its entry function in ``src/evaluation`` with
``_target_``, and its keys are exactly what that function takes, each one required (one source
for each default: the YAML); a key the entry does not take fails before any work, and so does a
benchmark name without a config. The input steps of the evaluate task (src/tasks/requirements.py)
belong to real entries and build only what the benchmark reads.
"""

from __future__ import annotations

import dataclasses
import inspect

import hydra
import pytest
from hydra import compose, initialize_config_dir

from src.tasks import requirements
from src.tasks.entry import CONFIG_DIR, set_project_root
from src.utils.config import ConfigError
from tests.helpers.paths import ROOT

BENCHMARKS = sorted(p.stem for p in (ROOT / "configs" / "benchmark").glob("*.yaml"))
RESERVED = {"_target_", "_convert_"}


def _compose(name: str, *overrides: str):
    set_project_root()
    with initialize_config_dir(version_base="1.3", config_dir=CONFIG_DIR):
        return compose("evaluate", overrides=[f"benchmark={name}", *overrides])


class _Captured(Exception):
    pass


def _taken_keys(entry, monkeypatch) -> tuple[dict, str | None]:
    """{name: has a default} of what the entry takes: its keyword parameters or, for an entry taking
    ``**benchmark``, the fields of the dataclass it loads them into (caught at its from_mapping call,
    before any work), with the ``where`` it names."""
    params = inspect.signature(entry.func).parameters
    if not any(p.kind is p.VAR_KEYWORD for p in params.values()):
        return {n: p.default is not p.empty for n, p in params.items()}, None
    seen = {}

    def capture(cls, values, where):
        seen.update(cls=cls, where=where)
        raise _Captured

    monkeypatch.setattr(f"{entry.func.__module__}.from_mapping", capture)
    with pytest.raises(_Captured):
        entry()
    fields = dataclasses.fields(seen["cls"])
    return {f.name: not (f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING)
            for f in fields}, seen["where"]


@pytest.mark.parametrize("name", BENCHMARKS)
def test_config_names_its_entry_and_is_its_keyword_arguments(name, monkeypatch):
    bench = _compose(name).benchmark
    assert bench.name == name and bench._target_.startswith("src.evaluation.")
    assert callable(hydra.utils.get_method(bench._target_))
    entry = hydra.utils.instantiate(bench, _partial_=True)
    taken, where = _taken_keys(entry, monkeypatch)
    assert set(taken) == set(bench) - RESERVED
    assert not [k for k, has_default in taken.items() if has_default]   # every value comes from the YAML
    assert where in (None, f"configs/benchmark/{name}.yaml")


@pytest.mark.parametrize("name", BENCHMARKS)
def test_unknown_key_is_an_error(name):
    entry = hydra.utils.instantiate(_compose(name, "+benchmark.not_a_key=1").benchmark, _partial_=True)
    with pytest.raises((TypeError, ConfigError), match="not_a_key"):
        entry()


def test_misspelt_benchmark_name_is_an_error():
    with pytest.raises(Exception, match="hdmapp"):
        _compose("hdmapp")


def test_input_steps_belong_to_benchmark_entries():
    targets = {_compose(name).benchmark._target_ for name in BENCHMARKS}
    assert set(requirements.BENCHMARK_INPUTS) <= targets


def test_hdmap_inputs_fit_the_prior_and_train_the_segmenter_only_for_maplite2(tmp_path, monkeypatch):
    fitted, trained = [], []
    monkeypatch.setattr(requirements, "ensure_prior", lambda path, overrides=(): fitted.append((path, overrides))
                        or path)
    monkeypatch.setattr(requirements.subprocess, "run", lambda cmd, **kw: trained.append(cmd))
    base = (f"benchmark.prior={tmp_path}/prior.json", f"benchmark.runs_dir={tmp_path}/runs",
            "benchmark.prior_train_overrides=['model.fit.seeds=[0]']")
    inputs = requirements.benchmark_inputs(_compose("hdmap", "benchmark.rows=[raw_osm,prior]", *base))
    assert inputs == {"prior": f"{tmp_path}/prior.json"} and not trained
    assert fitted == [(f"{tmp_path}/prior.json", ["model.fit.seeds=[0]"])]
    inputs = requirements.benchmark_inputs(_compose("hdmap", *base,
                                                    "benchmark.train_overrides=['trainer.max_epochs=1']"))
    run_dir = tmp_path / "runs" / "bev_deeplab"
    assert inputs["checkpoint"] == str(run_dir / "checkpoints" / "best.ckpt")
    (cmd,) = trained
    assert cmd[1:3] == ["train.py", "model=bev_deeplab"] and cmd[-1] == f"hydra.run.dir={run_dir}"
    assert "trainer.max_epochs=1" in cmd and any(c.startswith("data.root=") and c.endswith("bev_synth_osm")
                                                  for c in cmd)
    given = requirements.benchmark_inputs(_compose("bev_segmentation", f"benchmark.checkpoint={tmp_path}/my.ckpt"))
    assert given == {"checkpoint": f"{tmp_path}/my.ckpt"} and len(trained) == 1    # a given file is never trained


def test_road_inputs_write_the_world_and_train_only_missing_models(tmp_path, monkeypatch):
    worlds, trained = [], []
    monkeypatch.setattr("src.tasks.simulate.run", worlds.append)
    monkeypatch.setattr(requirements.subprocess, "run", lambda cmd, **kw: trained.append(cmd))
    inputs = requirements.benchmark_inputs(_compose(
        "road_segmentation", f"benchmark.data_root={tmp_path}/lidar", f"benchmark.runs_dir={tmp_path}/runs",
        "benchmark.models=[svm,pointnet]", f"benchmark.checkpoints.svm={tmp_path}/svm.ckpt"))
    (world,) = [w.world for w in worlds]       # `python simulate.py world=lidar world.root=<data_root>`
    assert world._target_ == "src.sim.lidar.dataset.generate_dataset" and world.root == f"{tmp_path}/lidar"
    assert world.seed == 0
    pointnet = tmp_path / "runs" / "road_pointnet" / "checkpoints" / "best.ckpt"
    assert inputs == {"checkpoints": {"svm": f"{tmp_path}/svm.ckpt", "pointnet": str(pointnet)}}
    (cmd,) = trained
    assert cmd[1:] == ["train.py", "model=pointnet", f"data.root={tmp_path}/lidar",
                       f"hydra.run.dir={tmp_path / 'runs' / 'road_pointnet'}"]


def test_grounded_and_weather_inputs(tmp_path):
    with pytest.raises(FileNotFoundError, match="runs.csv"):
        requirements.benchmark_inputs(_compose("multilane_mapping", f"data.root={tmp_path}/none",
                                           "data.generate_if_missing=false"))
    cfg = _compose("weather", f"data.root={tmp_path}/grounded", f"data.packed_dir={tmp_path}/packed")
    assert requirements.benchmark_inputs(cfg) == {"packed_dir": str(tmp_path / "packed" / "grounded")}
    cfg = _compose("weather", f"benchmark.packed_dir={tmp_path}/mine")
    assert requirements.benchmark_inputs(cfg) == {}
    assert requirements.benchmark_inputs(_compose("maplite")) == {}
