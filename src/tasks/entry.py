"""Shared start-up for the top-level Hydra entry points: project root, config location, and the
config of another task composed in process (a task that builds a missing input with another task,
src/tasks/requirements.py)."""

from __future__ import annotations

import os
from pathlib import Path

PROJECT_ROOT = Path(__file__).resolve().parents[2]
CONFIG_DIR = str(PROJECT_ROOT / "configs")


def set_project_root() -> None:
    """Export MAPLITE_ROOT so ``configs/paths/default.yaml`` resolves paths from the repository."""
    os.environ.setdefault("MAPLITE_ROOT", str(PROJECT_ROOT))


def compose_task_config(config_name: str, overrides=()):
    """``configs/<config_name>.yaml`` composed with ``overrides``, as its entry point would see it.

    Inside a running entry point Hydra is already initialised and composes with its search path;
    outside one (tests, scripts) this initialises it on ``configs/`` for the call.
    """
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    set_project_root()
    overrides = [str(o) for o in overrides]
    if GlobalHydra.instance().is_initialized():
        return compose(config_name=config_name, overrides=overrides)
    with initialize_config_dir(version_base="1.3", config_dir=CONFIG_DIR):
        return compose(config_name=config_name, overrides=overrides)
