"""The synthetic lidar world: HDL-64 geometry, labels, non-returns, per-laser bias, on-disk format
(thesis 3.3.2, 3.4.2)."""

import csv
import json

import numpy as np
import pytest

from src.data.lidar.labels import read_label_file
from src.data.lidar.pcd import read_scan_pcd
from src.sim.lidar.scan import render_scan
from src.sim.lidar.scene import (
    CAR,
    LANE_MARKING,
    ROAD,
    SIDEWALK,
    TERRAIN,
    SceneParams,
    draw_scene,
)
from src.sim.lidar.sensor import SensorParams, draw_lasers, nominal_elevations


@pytest.fixture(scope="module")
def scans():
    sensor = SensorParams(n_columns=256)
    lasers = draw_lasers(sensor, np.random.default_rng(0))
    out = {}
    for i, kind in enumerate(("rural", "rural_marked", "suburban")):
        rng = np.random.default_rng(i)
        out[kind] = render_scan(draw_scene(SceneParams(), rng, kind), sensor, lasers, rng)
    return out


def test_hdl64_elevations_span_the_datasheet():
    el = np.degrees(nominal_elevations(SensorParams()))
    assert len(el) == 64 and el[0] == pytest.approx(2.0) and el[-1] == pytest.approx(-24.33)
    assert np.all(np.diff(el) < 0)  # ring 0 = top laser


def test_full_revolution_has_about_130k_rays():
    p = SensorParams()
    assert 125_000 <= p.n_lasers * p.n_columns <= 135_000


def test_scans_hold_road_and_off_road_and_non_returns(scans):
    for kind, s in scans.items():
        sem = s.semantic[s.returned]
        assert (sem == ROAD).mean() > 0.1, kind
        assert (sem == TERRAIN).mean() > 0.1, kind
        assert 0.02 < (~s.returned).mean() < 0.5, kind
        assert np.all(s.xyz[~s.returned] == 0) and np.all(s.intensity[~s.returned] == 0)
        assert s.intensity.min() >= 0 and s.intensity.max() <= 1
    assert (scans["suburban"].semantic == SIDEWALK).any()
    assert (scans["rural_marked"].semantic == LANE_MARKING).any()


def test_road_is_flat_dark_and_below_the_sensor(scans):
    s = scans["rural"]
    road = s.returned & (s.semantic == ROAD)
    grass = s.returned & (s.semantic == TERRAIN)
    assert np.median(s.xyz[road, 2]) == pytest.approx(-1.73, abs=0.25)
    assert np.median(s.intensity[road]) < np.median(s.intensity[grass])


def test_per_laser_intensity_bias_is_visible():
    sensor = SensorParams(n_columns=256, bias_std=0.1, gain_std=0.0, intensity_noise=0.0)
    lasers = draw_lasers(sensor, np.random.default_rng(1))
    rng = np.random.default_rng(2)
    s = render_scan(draw_scene(SceneParams(), rng, "rural"), sensor, lasers, rng)
    road = s.returned & (s.semantic == ROAD)
    per_ring = {r: np.median(s.intensity[road & (s.ring == r)]) for r in range(40, 64) if (road & (s.ring == r)).sum() > 20}
    rings = list(per_ring)
    corr = np.corrcoef([per_ring[r] for r in rings], lasers.bias[rings])[0, 1]
    assert corr > 0.8


def test_scenes_have_vehicles_somewhere():
    rng = np.random.default_rng(5)
    kinds = [o.label for _ in range(5) for o in draw_scene(SceneParams(), rng, "suburban").objects]
    assert CAR in kinds


def test_dataset_on_disk(tiny_world):
    with open(tiny_world / "split.csv") as fp:
        rows = list(csv.DictReader(fp))
    assert [r["split"] for r in rows].count("test") == 2 and len(rows) == 6
    scan = read_scan_pcd(tiny_world / "scans" / f"{rows[0]['scan']}.pcd", tiny_world / "labels" / f"{rows[0]['scan']}.label")
    assert len(scan) == 64 * 256 and set(np.unique(scan.label)) <= {-1, 0, 1}
    assert scan.ring.max() == 63 and not scan.returned.all()
    sem = read_label_file(tiny_world / "labels" / f"{rows[0]['scan']}.label", len(scan))
    assert np.array_equal(scan.label == 1, np.isin(sem, (40, 44, 60)))
    manifest = json.loads((tiny_world / "manifest.json").read_text())
    assert manifest["counts"] == {"train": 3, "val": 1, "test": 2}


def test_complete_dataset_is_not_rewritten(tiny_world):
    from src.sim.lidar.dataset import generate_dataset

    summary = generate_dataset(str(tiny_world), n_train=3, n_val=1, n_test=2, seed=3, workers=1,
                               sensor={"n_columns": 256}, progress=False)
    assert summary["status"] == "complete, not rewritten"


def test_unknown_world_parameter_is_named(tmp_path):
    from src.sim.lidar.dataset import generate_dataset

    with pytest.raises(ValueError, match="n_colums"):
        generate_dataset(str(tmp_path), sensor={"n_colums": 10})
