"""Where a training run keeps its checkpoints (written by ``configs/callbacks/default.yaml``).

``train.py`` writes two: ``best.ckpt``, the epoch with the lowest monitored validation metric (the
model selected on the val split: what the benchmarks and the bench scripts score), and
``last.ckpt``, the latest epoch with its optimiser and schedule state (what a resume starts from).
"""

from __future__ import annotations

from pathlib import Path

SELECTED = "best.ckpt"


def selected_checkpoint(run_dir: str | Path) -> Path:
    """The val-selected checkpoint of the run in ``run_dir`` (may not exist yet)."""
    return Path(run_dir) / "checkpoints" / SELECTED

