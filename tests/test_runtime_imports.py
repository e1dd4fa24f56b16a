"""The car runtime, utils, geometry, maps and metrics import with torch, lightning, hydra and wandb unimportable
(ARCHITECTURE.md, "The torch boundary")."""

import pkgutil
import subprocess
import sys

import pytest

from tests.helpers.paths import ROOT

BLOCKER = """
import importlib.abc, sys
BLOCKED = {"torch", "lightning", "pytorch_lightning", "hydra", "wandb", "torchvision"}
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in BLOCKED:
            raise ImportError(f"{name} is blocked for the runtime")
sys.meta_path.insert(0, Block())
import importlib, pkgutil, src.utils, src.runtime, src.geometry, src.maps, src.evaluation.metrics
mods = []
for pkg in (src.utils, src.runtime, src.geometry, src.maps, src.evaluation.metrics):
    for info in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + "."):
        importlib.import_module(info.name)
        mods.append(info.name)
print(len(mods), "modules")
"""


@pytest.mark.slow         # a fresh interpreter that imports every module
def test_runtime_and_estimators_import_without_torch():
    result = subprocess.run([sys.executable, "-c", BLOCKER], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert "modules" in result.stdout


@pytest.mark.slow         # a fresh interpreter
def test_blocker_really_blocks():
    code = BLOCKER.split("import importlib, pkgutil")[0] + "import torch\n"
    result = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert result.returncode != 0 and "blocked" in result.stderr


def test_runtime_package_has_modules():
    import src.runtime

    assert any(True for _ in pkgutil.walk_packages(src.runtime.__path__))
