"""Where the tests find the repository, the real fixture data and the generated default dataset,
and the marks for tests that need them (ARCHITECTURE.md, Paths; Tests and experiments).

The real data folder follows ``paths.real_data_dir`` (src.utils.paths.real_data_dir:
$MAPLITE_REAL_DATA, else ../shared/data/real); a test on a real file skips when the file is absent.
Tests on the generated default dataset (``make data``) are marked ``slow`` and skip without it.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from src.utils.paths import PROJECT_ROOT, real_data_dir

ROOT = PROJECT_ROOT
REAL_DATA = real_data_dir()
SEMANTICKITTI = REAL_DATA / "lidar_semantickitti"                  # real scans 000000, 000001 (.bin, .label)
DATA = ROOT / "data"
GROUNDED = DATA / "grounded_synth"                                 # the default synthetic GROUNDED dataset
PACKED = DATA / "cache" / "grounded_packed" / "grounded_synth"      # ... packed by `train.py data_only=true`
BEV_OSM = DATA / "bev_synth_osm"                                   # the BEV world on OSM maps (`world=bev_osm`)
MAPLITE_PRIOR = DATA / "maplite_prior.json"                        # `train.py model=maplite_prior`


def need(path: Path) -> Path:
    """``path`` when the real fixture file is there; otherwise the calling test is skipped."""
    if not Path(path).is_file():
        pytest.skip(f"{path}: real fixture not present (set MAPLITE_REAL_DATA)")
    return Path(path)


def default_data_ready(*runs: str) -> bool:
    """The default dataset is generated (runs.csv) and packed (each of ``runs``, default run_0009)."""
    return (GROUNDED / "runs.csv").is_file() and all(
        (PACKED / run / "manifest.json").is_file() for run in (runs or ("run_0009",)))


def default_data_marks(*runs: str) -> list:
    """``slow`` plus a skip when the default dataset (and packed ``runs``) is absent; for ``pytestmark``."""
    return [pytest.mark.slow, pytest.mark.skipif(not default_data_ready(*runs),
                                                 reason="default synthetic dataset not packed (run `make data`)")]


def needs_default_data(test):
    """Decorator: ``test`` reads the generated default dataset (slow; skipped without it)."""
    for mark in default_data_marks():
        test = mark(test)
    return test
