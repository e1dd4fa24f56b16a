"""Shared fixtures: a tiny synthetic lidar dataset (256 azimuth columns) and the real SemanticKITTI scans."""

import pytest

from tests.helpers.paths import SEMANTICKITTI as REAL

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
