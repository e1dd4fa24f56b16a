"""Build what is missing before a step reads it (ARCHITECTURE.md, "Layers").

A benchmark (src/evaluation) or a datamodule (src/learning) only reads its input files and, when
one is missing, raises an error naming the file and the command that makes it. The tasks run the
steps here first, so that on a fresh clone ``python evaluate.py benchmark=hdmap`` fits the MapLite
prior and trains the BEV segmenter, and ``python train.py model=bev_deeplab`` writes the BEV world:

- :func:`ensure_prior`: the MapLite prior file (thesis 4.3.3), fitted in process by the train
  task (``train.py model=maplite_prior``; it reads only the BEV world's train HD map files);
- :func:`ensure_checkpoint`: a trained model, by ``train.py model=<name>`` in a subprocess (a
  training run is a Hydra run of its own: its folder holds the checkpoints and the logs);
- :func:`ensure_world`: a synthetic world, written in process by the simulate task;
- :func:`world_inputs` (simulate task), :func:`training_data` (train task) and
  :func:`benchmark_inputs` (evaluate task): what each of those needs for its configured target.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import hydra
from omegaconf import DictConfig, OmegaConf
from rich.console import Console

from src.tasks.data import ensure_grounded, pack_grounded, packed_root
from src.tasks.entry import PROJECT_ROOT, compose_task_config

console = Console()
BEV_SEGMENTER = "bev_deeplab"   # the model benchmark=bev_segmentation and benchmark=hdmap score
# keys of a data config that only the train task's data step (training_data) reads: not datamodule arguments
DATA_STEP_KEYS = ("generate_if_missing",)


# ---------------------------------------------------------------- the steps
def ensure_prior(path, overrides=()) -> Path:
    """``path`` as a Path, after fitting the MapLite prior into it (``train.py model=maplite_prior``,
    plus ``overrides``) when the file is missing."""
    from src.tasks.train import run as train

    path = Path(path)
    if not path.is_file():
        console.print(f"[yellow]{path} missing: python train.py model=maplite_prior[/yellow]")
        train(compose_task_config("train", ["model=maplite_prior", f"model.fit.out={path.resolve()}",
                                            *(overrides or [])]))
    return path


def ensure_checkpoint(model: str, run_dir, overrides=()) -> Path:
    """The val-selected checkpoint of ``run_dir`` (src.learning.checkpoints), after training
    ``train.py model=<model> hydra.run.dir=<run_dir>`` (plus ``overrides``) when it is missing."""
    from src.learning.checkpoints import selected_checkpoint

    ckpt = selected_checkpoint(run_dir)
    if not ckpt.is_file():
        console.print(f"[yellow]{ckpt} missing: python train.py model={model}[/yellow]")
        subprocess.run([sys.executable, "train.py", f"model={model}", *(overrides or []), f"hydra.run.dir={run_dir}"],
                       cwd=PROJECT_ROOT, check=True)
    return ckpt


def ensure_world(root, marker: str, world: str, overrides=()) -> Path:
    """``root`` after writing ``simulate.py world=<world> world.root=<root>`` (plus ``overrides``)
    there when ``root/marker`` (a file the world's readers need, written at its end) is missing."""
    from src.tasks.simulate import run as simulate

    root = Path(root)
    if not (root / marker).is_file():
        args = [f"world={world}", f"world.root={root.resolve()}", *(overrides or [])]
        console.print(f"[yellow]{root / marker} missing: python simulate.py {' '.join(args)}[/yellow]")
        simulate(compose_task_config("simulate", args))
    return root


# ---------------------------------------------------------------- per task
def world_inputs(world: DictConfig) -> None:
    """What a world generator reads: the MapLite prior its OSM HD maps are drawn from
    (``osm_maps.prior`` of world=bev_osm, src.sim.bev.osm_hd_maps)."""
    prior = OmegaConf.select(world, "osm_maps.prior")
    if prior:
        ensure_prior(prior)


def training_data(cfg: DictConfig) -> None:
    """The train task's data step for the configured datamodule: the GROUNDED runs packed for the
    LGPRNet windows (src/tasks/data.py; the synthetic default generated first when
    ``data.generate_if_missing``), and when ``data.generate_if_missing`` the BEV world for the BEV
    segmenter (``simulate.py world=${data.world}``) and the lidar world for the road segmenters
    (``simulate.py world=lidar``, source=synthetic). Other datamodules read their data as it is."""
    from src.data.bev.frames import MANIFEST
    from src.learning.bev_segmentation.datamodule import BevDataModule
    from src.learning.lgprnet.datamodule import LGPRWindowDataModule
    from src.learning.road_segmentation.datamodule import LidarDataModule
    from src.learning.road_segmentation.dataset import SPLIT_FILE

    datamodule = hydra.utils.get_class(cfg.data._target_)
    if issubclass(datamodule, LGPRWindowDataModule):
        pack_grounded(cfg)
    elif issubclass(datamodule, BevDataModule) and cfg.data.generate_if_missing:
        ensure_world(cfg.data.root, MANIFEST, cfg.data.world, cfg.data.world_overrides)
    elif issubclass(datamodule, LidarDataModule) and cfg.data.generate_if_missing and cfg.data.source == "synthetic":
        ensure_world(cfg.data.root, SPLIT_FILE, "lidar")


def datamodule_config(data: DictConfig) -> dict:
    """The ``data`` config the datamodule is instantiated from: resolved, without :data:`DATA_STEP_KEYS`."""
    values = OmegaConf.to_container(data, resolve=True)
    return {k: v for k, v in values.items() if k not in DATA_STEP_KEYS}


def benchmark_inputs(cfg: DictConfig) -> dict:
    """Build what the configured benchmark reads; returns the keyword arguments (resolved input
    paths) the evaluate task passes on top of the benchmark config."""
    step = BENCHMARK_INPUTS.get(cfg.benchmark._target_)
    return step(cfg) if step else {}


def _grounded(cfg: DictConfig) -> dict:
    ensure_grounded(cfg)   # the challenge reads the dataset at benchmark.dataset = data.root
    return {}


def _weather(cfg: DictConfig) -> dict:
    """The packed runs the LGPR localizers read: ``benchmark.packed_dir``, or where the data step packs data.root."""
    return {} if cfg.benchmark.packed_dir else {"packed_dir": str(packed_root(cfg))}


def _bev_checkpoint(b: DictConfig) -> str:
    """``benchmark.checkpoint`` as given, or the segmenter trained into ``runs_dir/bev_deeplab`` (when missing)."""
    if b.checkpoint:
        return str(b.checkpoint)
    return str(ensure_checkpoint(BEV_SEGMENTER, Path(b.runs_dir) / BEV_SEGMENTER,
                                 [f"data.root={b.data_root}", *b.train_overrides]))


def _bev_segmentation(cfg: DictConfig) -> dict:
    return {"checkpoint": _bev_checkpoint(cfg.benchmark)}


def _hdmap(cfg: DictConfig) -> dict:
    b = cfg.benchmark
    inputs = {"prior": str(ensure_prior(b.prior, b.prior_train_overrides))}
    if "maplite2" in b.rows:   # only the MapLite 2.0 row runs the segmenter
        inputs["checkpoint"] = _bev_checkpoint(b)
    return inputs


def _road_segmentation(cfg: DictConfig) -> dict:
    """The lidar world at ``data_root`` (``simulate.py world=lidar``) and a checkpoint per
    evaluated model: as given in ``checkpoints``, or trained into ``runs_dir/road_<model>``."""
    from src.learning.road_segmentation.dataset import SPLIT_FILE

    b = cfg.benchmark
    ensure_world(b.data_root, SPLIT_FILE, "lidar")
    checkpoints = {}
    for name in b.models:
        given = b.checkpoints.get(name)
        checkpoints[name] = str(given) if given else str(ensure_checkpoint(
            name, Path(b.runs_dir) / f"road_{name}", [f"data.root={b.data_root}"]))
    return {"checkpoints": checkpoints}


# benchmark entry function (configs/benchmark/*.yaml ``_target_``) -> the step that builds its inputs;
# a benchmark without an entry reads only files it is given
BENCHMARK_INPUTS = {
    "src.evaluation.grounded.localization_in_weather": _grounded,
    "src.evaluation.grounded.multilane_mapping": _grounded,
    "src.evaluation.weather.run_weather_benchmark": _weather,
    "src.evaluation.bev_segmentation.run_benchmark": _bev_segmentation,
    "src.evaluation.hdmap.run_benchmark": _hdmap,
    "src.evaluation.road_segmentation.run_benchmark": _road_segmentation,
}
