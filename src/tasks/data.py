"""The GROUNDED data step shared by train/evaluate: find the dataset at ``data.root`` or generate
the synthetic default there, then (for training) pack every run (SPEC sections 3-4)."""

from __future__ import annotations

from pathlib import Path

import hydra
from omegaconf import DictConfig
from rich.console import Console

console = Console()


def ensure_grounded(cfg: DictConfig):
    """Open the GROUNDED dataset at ``cfg.data.root``; generate the synthetic default first when
    the folder holds no runs.csv and ``data.generate_if_missing`` is set."""
    from src.data.grounded.reader import GroundedDataset

    root = Path(cfg.data.root)
    if not (root / "runs.csv").exists():
        if not cfg.data.get("generate_if_missing", False) or "synthetic" not in cfg:
            raise FileNotFoundError(
                f"{root}/runs.csv: no GROUNDED dataset at data.root; point data.root at the folder holding runs.csv"
            )
        console.print(f"[bold]data[/bold]: no dataset at {root}; generating the synthetic default")
        hydra.utils.instantiate(cfg.synthetic, root=str(root), _convert_="all")
    return GroundedDataset(root)


def pack_grounded(cfg: DictConfig) -> dict:
    """Pack all runs of the dataset into ``data.packed_dir/<dataset folder>/run_XXXX`` (resumable)."""
    from src.data.grounded.packer import pack_run

    dataset = ensure_grounded(cfg)
    root = Path(cfg.data.root)
    packed_root = Path(cfg.data.packed_dir) / root.resolve().name
    kinds = tuple(cfg.data.get("kinds", ("gmr",)))
    frames = 0
    for info in dataset.runs:
        frames += len(pack_run(dataset, info.run_id, packed_root / info.dirname, kinds=kinds))
    summary = {"root": str(root), "runs": len(dataset.runs), "frames": frames, "packed": str(packed_root)}
    console.print(f"[bold]data[/bold]: {summary['runs']} runs, {frames} LGPR frames packed in {packed_root}")
    return summary
