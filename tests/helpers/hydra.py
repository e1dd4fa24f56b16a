"""Compose the project's Hydra configs in a test, as the entry points would (ARCHITECTURE.md, Configuration)."""

from __future__ import annotations

from tests.helpers.paths import ROOT

CONFIGS = ROOT / "configs"


def compose(config_name: str, overrides=()):
    """The composed ``configs/<config_name>.yaml`` with ``overrides`` (unresolved, as Hydra returns it)."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir

    with initialize_config_dir(config_dir=str(CONFIGS), version_base="1.3"):
        return hydra_compose(config_name=config_name, overrides=list(overrides))
