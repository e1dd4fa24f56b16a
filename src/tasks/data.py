"""The GROUNDED data step shared by train/evaluate (thesis 6.4; ARCHITECTURE.md, "Data flow"):
find the dataset at ``data.root`` or generate the synthetic default there, then (for training and
the LGPR localizers' benchmark) pack every run into ``data.packed_dir``."""

from __future__ import annotations

from pathlib import Path

import hydra
from omegaconf import DictConfig
from rich.console import Console

from src.utils.paths import display_path

console = Console()


def ensure_grounded(cfg: DictConfig):
    """Open the GROUNDED dataset at ``cfg.data.root``; generate the synthetic default first when
    the folder holds no runs.csv and ``data.generate_if_missing`` is set."""
    from src.data.grounded.reader import GroundedDataset

    root = Path(cfg.data.root)
    if not (root / "runs.csv").exists():
        if not cfg.data.generate_if_missing:
            raise FileNotFoundError(
                f"{root}/runs.csv: no GROUNDED dataset at data.root; point data.root at the folder holding runs.csv"
            )
        console.print(f"[bold]data[/bold]: no dataset at {root}; generating the synthetic default")
        hydra.utils.instantiate(cfg.synthetic, root=str(root), _convert_="all")
    return GroundedDataset(root)


def packed_root(cfg: DictConfig) -> Path:
    """Where :func:`pack_grounded` packs the dataset of ``data.root``: ``data.packed_dir/<its folder name>``."""
    return Path(cfg.data.packed_dir) / Path(cfg.data.root).resolve().name


def pack_grounded(cfg: DictConfig) -> dict:
    """Pack all runs of the dataset into ``packed_root(cfg)/run_XXXX`` (resumable)."""
    from src.data.grounded.packer import pack_run

    dataset = ensure_grounded(cfg)
    root = Path(cfg.data.root)
    packed = packed_root(cfg)
    kinds = tuple(cfg.data.kinds)
    frames = 0
    for info in dataset.runs:
        frames += len(pack_run(dataset, info.run_id, packed / info.dirname, kinds=kinds))
    summary = {"root": display_path(root), "runs": len(dataset.runs), "frames": frames, "packed": display_path(packed)}
    console.print(f"[bold]data[/bold]: {summary['runs']} runs, {frames} LGPR frames packed in {packed}")
    return summary
