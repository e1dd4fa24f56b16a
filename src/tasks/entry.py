"""Shared start-up for the top-level Hydra entry points: project root and config location."""

from __future__ import annotations

import os
from pathlib import Path

PROJECT_ROOT = Path(__file__).resolve().parents[2]
CONFIG_DIR = str(PROJECT_ROOT / "configs")


def set_project_root() -> None:
    """Export MAPLITE_ROOT so ``configs/paths/default.yaml`` resolves paths from the repository."""
    os.environ.setdefault("MAPLITE_ROOT", str(PROJECT_ROOT))
