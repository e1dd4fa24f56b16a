"""`python simulate.py world=<name>`: build a synthetic world and write it in the real on-disk format.

The world config (``configs/world/<name>.yaml``) names its generator with ``_target_``; this task
builds what the generator reads and is missing (the MapLite prior of world=bev_osm,
src/tasks/requirements.py), instantiates it and prints what was written (ARCHITECTURE.md, "Data flow").
"""

from __future__ import annotations

import hydra
from omegaconf import DictConfig
from rich.console import Console

from src.tasks.requirements import world_inputs


def run(cfg: DictConfig) -> dict:
    console = Console()
    console.print(f"[bold]simulate[/bold] world -> {cfg.world.get('root', '?')}")
    world_inputs(cfg.world)
    summary = hydra.utils.instantiate(cfg.world, _convert_="all")
    if isinstance(summary, dict):
        for key, value in summary.items():
            console.print(f"  {key}: {value}")
    return summary
