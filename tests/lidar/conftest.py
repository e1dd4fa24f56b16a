"""Shared fixtures: a tiny synthetic lidar dataset (256 azimuth columns) and the real SemanticKITTI scans."""

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
REAL = Path(os.environ.get("MAPLITE_REAL_DATA", ROOT.parent / "shared" / "data" / "real")) / "lidar_semantickitti"
TINY_SENSOR = {"n_columns": 256}


@pytest.fixture(scope="session")
def tiny_world(tmp_path_factory):
    from src.sim.lidar.dataset import generate_dataset

    root = tmp_path_factory.mktemp("lidar_world")
    generate_dataset(str(root), n_train=3, n_val=1, n_test=2, seed=3, workers=1, sensor=TINY_SENSOR, progress=False)
    return root


@pytest.fixture(scope="session")
def real_dir():
    if not (REAL / "000000.bin").is_file():
        pytest.skip(f"{REAL}: SemanticKITTI fixtures not present")
    return REAL
