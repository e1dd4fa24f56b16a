"""One source for every default (ARCHITECTURE.md, "Configuration").

Each config YAML that fills a dataclass or a constructor holds the same values as the defaults of
the fields / arguments it fills, so that a value changed in one place cannot silently differ from
the other: every key's YAML value must equal its default, unless the key is

- the only source of its value (a field or argument without a default), or
- listed in ``OVERRIDES`` with the reason the config deliberately departs from the code default
  (another preset of the same class, a feature the code has off by default), or
- listed in ``PENDING``: a disagreement in files another part of the project owns, still to be
  resolved there (the YAML holds the value the committed results were made with).

An entry of either table whose key no longer disagrees fails too: the tables stay exact.

A key the target does not accept fails as well (the loaders reject it: a ConfigError at run time).
Interpolations (``${...}``) are skipped: their value is another config's. Floats compare exactly.
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import numbers
from pathlib import Path

import numpy as np
import pytest
import yaml

from src.utils.config import ConfigError, from_mapping

ROOT = Path(__file__).resolve().parents[1]
REQUIRED = object()        # a field / argument without a default: the config is its only source

# (config file, dotted key) -> why the config departs from the code default
OVERRIDES = {
    ("configs/model/lgprnet.yaml", "model.stem_width"):
        "None = the width of the rest (the thesis's uniform GoogLeNet widths); the CPU config widens the stem",
    ("configs/model/lgprnet.yaml", "model.pairing_shifts"):
        "() = the thesis's input (frames only); the config adds target x frame products (ours)",
    ("configs/model/lgprnet.yaml", "model.corr_shifts"):
        "() = no correlation features (the thesis's network); the config turns them on (ours)",
    ("configs/model/lgprnet.yaml", "model.lateral_refine"):
        "True = the fc regresses every output (the thesis); the config reads lateral off the correlation peak",
    ("configs/model/lgprnet.yaml", "model.torch_threads"):
        "None = torch's default; the CPU config pins one intra-op thread (machine-dependent)",
    ("configs/model/bev_deeplab.yaml", "model.epochs"): "None = trainer.max_epochs; the config's CPU-sized budget",
    ("configs/model/bev_deeplab.yaml", "model.class_weights"):
        "None = plain cross-entropy (thesis 4.3.2); the config weighs classes by frequency (ours)",
    ("configs/model/bev_deeplab.yaml", "model.dice_weight"): "0 = no Dice term (thesis); on in the config (ours)",
    ("configs/model/bev_deeplab.yaml", "model.dice_classes"):
        "used only with dice_weight > 0; None = [lane_line]",
    ("configs/model/bev_deeplab.yaml", "model.ema_decay"): "None = no weight EMA (thesis); on in the config (ours)",
    ("configs/model/bev_deeplab.yaml", "model.channels_last"):
        "False = NCHW, the portable layout; the config's NHWC is faster on this project's CPU",
    ("configs/model/bev_deeplab.yaml", "model.net.decoder"):
        "False = DeepLabv3's plain head (thesis); the config adds the fine decoder (ours)",
    ("configs/model/pointnet.yaml", "model.epochs"): "None = trainer.max_epochs; the config's CPU-sized budget",
    ("configs/model/sparseconv.yaml", "model.name"): "RoadNetModule's second architecture (defaults: PointNet's)",
    ("configs/model/sparseconv.yaml", "model.arch"): "RoadNetModule's second architecture (defaults: PointNet's)",
    ("configs/model/sparseconv.yaml", "model.lr"): "the sparse U-Net's own rate (defaults: PointNet's)",
    ("configs/model/sparseconv.yaml", "model.epochs"): "None = trainer.max_epochs; the config's CPU-sized budget",
    ("configs/world/bev.yaml", "sizes.full.frame.grid_m"): "the GPU-sized preset (world size=full): 384 x 384 cells",
    ("configs/world/bev.yaml", "sizes.full.frame.region_margin_m"):
        "the GPU-sized preset: ground beyond its larger grid's half diagonal",
}

# disagreements in files this test does not own; resolve them there (make the code default equal the
# YAML value, the one the committed results were made with), then delete the entry
PENDING: dict = {}


def _target(dotted: str):
    module, name = dotted.rsplit(".", 1)
    return getattr(importlib.import_module(module), name)


def defaults(target) -> dict:
    """{name: default} of a dataclass's init fields or a callable's keyword arguments (REQUIRED: none)."""
    if dataclasses.is_dataclass(target):
        out = {}
        for f in dataclasses.fields(target):
            if f.init:
                out[f.name] = (f.default if f.default is not dataclasses.MISSING else
                               f.default_factory() if f.default_factory is not dataclasses.MISSING else REQUIRED)
        return out
    kinds = (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
    return {n: (REQUIRED if p.default is p.empty else p.default)
            for n, p in inspect.signature(target).parameters.items() if p.kind in kinds}


def same(a, b) -> bool:
    """Equal as config values: lists and tuples alike, bools only with bools, numbers exactly."""
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    bools = (bool, np.bool_)
    if isinstance(a, bools) or isinstance(b, bools):
        return isinstance(a, bools) and isinstance(b, bools) and bool(a) == bool(b)
    if isinstance(a, numbers.Number) and isinstance(b, numbers.Number):
        return a == b
    return type(a) is type(b) and a == b


def interpolated(value) -> bool:
    """The value is (or holds) an interpolation: another config's value."""
    if isinstance(value, dict):
        return any(interpolated(v) for v in value.values())
    if isinstance(value, (list, tuple)):
        return any(interpolated(v) for v in value)
    return isinstance(value, str) and "${" in value


def disagreements(values: dict, target, where: str, nested: dict | None = None) -> dict:
    """{dotted key: (yaml value, default)} for the keys of ``values`` that differ from ``target``'s defaults.

    ``nested`` maps a key to the target its (mapping) value fills when that is not a dataclass default."""
    found = {}
    d = defaults(target)
    for key, value in values.items():
        if key.startswith("_") or key == "defaults":
            continue
        name = f"{where}.{key}" if where else key
        if key not in d:
            found[name] = (value, "<not accepted>")
        elif interpolated(value):
            continue
        elif nested and key in nested:
            found.update(disagreements(value or {}, nested[key], name))
        elif isinstance(value, dict) and dataclasses.is_dataclass(d[key]):
            found.update(disagreements(value, type(d[key]), name))
        elif d[key] is not REQUIRED and not same(value, d[key]):
            found[name] = (value, d[key])
    return found


def load(path: str) -> dict:
    return yaml.safe_load((ROOT / path).read_text()) or {}


def check(path: str, found: dict) -> None:
    listed = {k for (p, k) in list(OVERRIDES) + list(PENDING) if p == path}
    stale = sorted(listed - set(found))
    assert not stale, f"{path}: listed in OVERRIDES / PENDING but equal to the code default now: {stale}"
    new = {k: v for k, v in found.items() if k not in listed}
    assert not new, f"{path}: YAML value != code default, as (yaml, default): {new}"


def sections(cfg: dict, targets: dict) -> dict:
    found = {}
    for key, target in targets.items():
        found.update(disagreements(cfg.get(key) or {}, target, key))
    return found


# ---- the MapLite stack and world -------------------------------------------------------------------
def test_maplite_stack():
    from src.runtime.maplite.stack import StackParams

    check("configs/maplite/stack.yaml", disagreements(load("configs/maplite/stack.yaml"), StackParams, ""))


def test_maplite_world():
    from src.sim.maplite.closed_loop import SimParams
    from src.sim.maplite.sensors import SensorParams
    from src.sim.maplite.vehicle import VehicleParams
    from src.sim.maplite.world import WorldParams

    cfg = load("configs/maplite/world.yaml")
    # map and exclude_highways are read by src.evaluation.maplite.load_scenario, not a dataclass
    assert set(cfg) == {"map", "exclude_highways", "world", "sensors", "vehicle", "sim"}
    check("configs/maplite/world.yaml", sections(cfg, {"world": WorldParams, "sensors": SensorParams,
                                                       "vehicle": VehicleParams, "sim": SimParams}))


# ---- MapLite 2.0 ---------------------------------------------------------------------------------
def test_maplite2_pipeline_and_hdmap_estimator():
    from src.runtime.maplite2.hdmap.estimator import HDMapEstimatorParams
    from src.runtime.maplite2.pipeline import PipelineParams

    cfg = load("configs/maplite2/pipeline.yaml")
    assert cfg.pop("estimator_config") == "configs/estimator/hdmap.yaml" and cfg.pop("estimator") == {}
    check("configs/maplite2/pipeline.yaml", disagreements(cfg, PipelineParams, ""))
    check("configs/estimator/hdmap.yaml", disagreements(load("configs/estimator/hdmap.yaml"), HDMapEstimatorParams, ""))


# ---- LGPR ----------------------------------------------------------------------------------------
def test_lgpr_correlation():
    from src.runtime.lgpr.correlation import CorrelationConfig, RunConfig

    path = "configs/estimator/lgpr_correlation.yaml"
    cfg = load(path)
    levels = cfg.pop("levels")
    run_keys = {f.name for f in dataclasses.fields(RunConfig)}
    found = disagreements({k: v for k, v in cfg.items() if k in run_keys}, RunConfig, "")
    found.update(disagreements({k: v for k, v in cfg.items() if k not in run_keys}, CorrelationConfig, ""))
    default_levels = CorrelationConfig().levels
    assert [lv["name"] for lv in levels] == [lv.name for lv in default_levels]
    for i, (level, default) in enumerate(zip(levels, default_levels)):
        for key, value in level.items():       # the YAML gives angles in degrees, SearchLevel radians
            if key.endswith("_deg"):
                key, value = key[:-4] + "_rad", float(np.radians(value))
            if not same(value, getattr(default, key)):
                found[f"levels.{i}.{key}"] = (value, getattr(default, key))
    check(path, found)


def test_lgpr_world():
    from src.sim.lgpr.calibration import DriftParams
    from src.sim.lgpr.dataset import generate_dataset
    from src.sim.lgpr.radar import RadarParams
    from src.sim.lgpr.routes import RouteParams
    from src.sim.lgpr.runs import CatalogueParams
    from src.sim.lgpr.subsurface import SubsurfaceParams
    from src.sim.lgpr.vehicle import SensorParams, VehicleParams
    from src.sim.lgpr.weather import WeatherParams

    cfg = load("configs/world/lgpr.yaml")
    targets = {"subsurface": SubsurfaceParams, "radar": RadarParams, "weather": WeatherParams,
               "calibration": DriftParams, "vehicle": VehicleParams, "sensors": SensorParams,
               "routes": RouteParams, "catalogue": CatalogueParams}
    found = sections(cfg, targets)
    found.update(disagreements({k: v for k, v in cfg.items() if k not in targets}, generate_dataset, ""))
    check("configs/world/lgpr.yaml", found)


# ---- lidar and BEV worlds ----------------------------------------------------------------------------
def test_lidar_world():
    from src.sim.lidar.dataset import generate_dataset
    from src.sim.lidar.scene import SceneParams
    from src.sim.lidar.sensor import SensorParams

    cfg = load("configs/world/lidar.yaml")
    found = sections(cfg, {"sensor": SensorParams, "scene": SceneParams})
    found.update(disagreements({k: v for k, v in cfg.items() if k not in ("sensor", "scene")}, generate_dataset, ""))
    check("configs/world/lidar.yaml", found)


def test_bev_worlds():
    from src.sim.bev.cameras import CameraParams
    from src.sim.bev.drive import DriveParams
    from src.sim.bev.lidar import LidarParams
    from src.sim.bev.osm_hd_maps import SynthParams, synthesise
    from src.sim.bev.scene import SceneParams
    from src.sim.bev.world import FrameParams, generate

    cfg = load("configs/world/bev.yaml")
    targets = {"frame": FrameParams, "drive": DriveParams, "lidar": LidarParams, "cameras": CameraParams,
               "scene": SceneParams}
    found = sections(cfg, targets)
    found.update(disagreements({k: v for k, v in cfg.items() if k not in targets}, generate, ""))
    for size, preset in cfg["sizes"].items():
        found.update(disagreements(preset.get("frame") or {}, FrameParams, f"sizes.{size}.frame"))
    check("configs/world/bev.yaml", found)

    osm = load("configs/world/bev_osm.yaml")["osm_maps"]
    check("configs/world/bev_osm.yaml", disagreements(osm, synthesise, "osm_maps", nested={"params": SynthParams}))


# ---- models (LightningModule __init__, nets, estimator fits) and data modules ---------------------------
NETS = {"src.learning.bev_segmentation.module.BevSegmentationModule": "src.learning.bev_segmentation.deeplab.BevDeepLab",
        ("src.learning.road_segmentation.module.RoadNetModule", "pointnet"):
            "src.learning.road_segmentation.pointnet.PointNetSeg",
        ("src.learning.road_segmentation.module.RoadNetModule", "sparseconv"):
            "src.learning.road_segmentation.sparseconv_unet.SparseConvUNet"}
MODELS = sorted(p.name for p in (ROOT / "configs" / "model").glob("*.yaml"))


@pytest.mark.parametrize("name", MODELS)
def test_model_configs(name):
    path = f"configs/model/{name}"
    model = load(path)["model"]
    if "fit" in model:          # an offline estimator fit (src/tasks/train.py fit_estimator)
        fit = dict(model["fit"])
        found = disagreements(fit, _target(fit.pop("_target_")), "model.fit")
        check(path, found)
        return
    nested = {}
    net = NETS.get(model["_target_"]) or NETS.get((model["_target_"], model.get("arch")))
    if net:
        nested["net"] = _target(net)
    if "geometry" in model:
        from src.runtime.lgpr.windows import WindowGeometry

        nested["geometry"] = WindowGeometry
    check(path, disagreements(model, _target(model["_target_"]), "model", nested=nested))


@pytest.mark.parametrize("name", ["bev.yaml", "lgpr_windows.yaml", "lidar.yaml"])
def test_data_configs(name):
    from src.tasks.requirements import DATA_STEP_KEYS

    path = f"configs/data/{name}"
    cfg = load(path)
    for key in DATA_STEP_KEYS:      # read by the train task's data step, not passed to the datamodule
        cfg.pop(key, None)
    check(path, disagreements(cfg, _target(cfg["_target_"]), ""))


# ---- the loader ------------------------------------------------------------------------------------
def test_from_mapping_fills_nested_dataclasses_and_names_unknown_keys():
    from src.runtime.maplite.stack import StackParams
    from src.runtime.maplite2.pipeline import load_pipeline_params

    p = from_mapping(StackParams, {"lookahead": 6.0, "steer_pid": [1, 2, 3], "reg": {"levels": [[1.0, 0.02, 3]]}},
                     "configs/maplite/stack.yaml")
    assert p.lookahead == 6.0 and p.steer_pid == (1, 2, 3) and p.reg.levels == ((1.0, 0.02, 3),)
    assert p.var == StackParams().var and from_mapping(StackParams, None, "x") == StackParams()
    assert from_mapping(StackParams, p, "x") is p
    with pytest.raises(ConfigError, match=r"^configs/maplite/stack.yaml.reg: unknown keys \['r_x'\]; expected some of"):
        from_mapping(StackParams, {"reg": {"r_x": 1.0}}, "configs/maplite/stack.yaml")
    with pytest.raises(ConfigError, match=r"^configs/maplite2/pipeline.yaml: max_scans=0; expected an integer >= 1"):
        load_pipeline_params({"max_scans": 0})


def test_defaults_same_and_disagreements_known_answers():
    @dataclasses.dataclass
    class P:
        e: float
        a: float = 0.05 ** 2
        b: tuple = (1, 2)
        c: int = dataclasses.field(default_factory=lambda: 3)
        d: str = dataclasses.field(default="x", init=False)

    assert defaults(P) == {"e": REQUIRED, "a": 0.05 ** 2, "b": (1, 2), "c": 3}
    assert disagreements({"a": 0.0025, "b": [1, 2], "c": 3.0, "e": 1.0, "f": 0}, P, "") == {
        "a": (0.0025, 0.05 ** 2), "f": (0, "<not accepted>")}       # 0.05 ** 2 is not 0.0025 exactly
    assert not same(True, 1) and same([1, [2.0]], (1, (2,))) and not same("1", 1) and same(None, None)
