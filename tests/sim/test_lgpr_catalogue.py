"""Run catalogue (default and full, Table 6.3), route geometry and the world config."""

import inspect
from collections import Counter

import numpy as np
import pytest
import yaml

from src.data.grounded.layout import LANES, ROAD_TYPES, WEATHERS
from src.sim.lgpr.dataset import WorldParams, build_plan, generate_dataset
from src.sim.lgpr.routes import RouteParams, default_routes, full_routes, min_route_distance
from src.sim.lgpr.runs import GROUNDED_TOTAL_KM, TABLE_6_3_KM, CatalogueParams, km_by, plan, shares
from tests.helpers.paths import ROOT

CONFIG = ROOT / "configs" / "world" / "lgpr.yaml"


def test_default_catalogue_counts():
    routes, plans = plan("default", 0)
    assert len(routes) >= 6
    assert Counter(r.road_type for r in routes) == Counter({"urban": 2, "rural": 2, "highway": 2})
    right = [p.info for p in plans if p.info.lane == "right"]
    per_route_weather = Counter((i.route_id, i.weather) for i in right)
    # every route in every weather, in pairs; the multi-lane routes add one right run in clear
    for r in routes:
        for w in WEATHERS:
            assert per_route_weather[(r.route_id, w)] >= 2
    assert sum(v for (_, w), v in per_route_weather.items()) == 36 + 2
    multilane_routes = {p.info.route_id for p in plans if p.info.lane == "changing"}
    assert len(multilane_routes) == 2
    for rid in multilane_routes:
        assert {p.info.lane for p in plans if p.info.route_id == rid} == set(LANES)
    assert len(plans) == 44
    assert [p.run_id for p in plans] == list(range(1, 45))
    assert {p.info.direction for p in plans} == {-1, 1}  # both directions
    for p in plans:
        assert (p.severity == 0.0) == (p.info.weather == "clear")


def test_runs_of_a_route_and_condition_share_lane_and_direction():
    _, plans = plan("default", 0)
    groups = {}
    for p in plans:
        key = (p.info.route_id, p.info.weather, p.info.lane)
        groups.setdefault(key, set()).add(p.info.direction)
    assert all(len(d) == 1 for d in groups.values())


@pytest.mark.parametrize("size", ["default", "full"])
def test_every_run_has_its_own_day_in_its_season(size):
    _, plans = plan(size, 0)
    dates = [p.info.date for p in plans]
    assert len(set(dates)) == len(dates)  # different days -> different calibration drift
    months = {w: {int(p.info.date[5:7]) for p in plans if p.info.weather == w} for w in WEATHERS}
    assert max(months["snow"]) <= 3 and min(months["clear"]) >= 5
    assert all(8.0 <= p.hour <= 16.0 for p in plans)


def test_full_catalogue_mirrors_table_6_3():
    routes, plans = plan("full", 0)
    assert len(plans) == 108
    total = sum(p.info.length for p in plans)
    assert total == pytest.approx(GROUNDED_TOTAL_KM * CatalogueParams().full_scale, rel=0.01)
    for field, table in TABLE_6_3_KM.items():
        got = shares(km_by(plans, field))
        want = shares(table)
        assert set(got) == set(want)
        for k in want:
            assert got[k] == pytest.approx(want[k], abs=0.003), (field, k)
    assert {p.info.road_type for p in plans} == set(ROAD_TYPES)
    # rural routes are the multi-lane routes; changing runs only there
    assert {p.info.road_type for p in plans if p.info.lane != "right"} == {"rural"}
    # counts scale with full_scale, proportions do not
    _, big = plan("full", 0, CatalogueParams(full_scale=1.0))
    assert sum(p.info.length for p in big) == pytest.approx(GROUNDED_TOTAL_KM, rel=0.01)


def test_plan_is_deterministic_and_seeded():
    a = plan("default", 0)[1]
    b = plan("default", 0)[1]
    c = plan("default", 1)[1]
    assert [p.severity for p in a] == [p.severity for p in b]
    assert [p.seed for p in a] != [p.seed for p in c]
    with pytest.raises(ValueError, match="size"):
        plan("huge", 0)


def test_default_routes_are_real_shapes_and_disjoint():
    routes = default_routes(("urban", "rural", "highway", "urban", "rural", "highway"), 170.0)
    assert len(routes) == 6
    assert min_route_distance(routes) > 20.0
    for r in routes:
        assert r.length_m == pytest.approx(170.0, abs=2.0)
        assert r.epsg == 32632  # UTM 32N: Karlsruhe
        lon, lat = r.lonlat()
        assert 8.3 < lon.min() and lon.max() < 8.5 and 48.95 < lat.min() and lat.max() < 49.1
        assert np.abs(r.curvature).max() > 0.01  # real streets turn
        step = np.hypot(*np.diff(r.xy, axis=0).T)
        assert np.allclose(step, RouteParams().step_m, atol=0.02)


def test_full_routes_are_disjoint_tiles():
    routes, plans = plan("full", 0)
    geo = full_routes(tuple(r.road_type for r in routes), tuple(r.length_m for r in routes), seed=0)
    assert len(geo) == len(routes) == 14
    assert min_route_distance(geo) > 500.0
    for r, want in zip(geo, routes):
        assert r.length_m == pytest.approx(want.length_m, rel=0.02)


def test_build_plan_matches_routes_to_plans():
    routes, plans = build_plan(WorldParams.build())
    ids = {r.route_id for r in routes}
    assert {p.info.route_id for p in plans} <= ids


def _resolved_config():
    cfg = yaml.safe_load(CONFIG.read_text())
    cfg["root"], cfg["size"], cfg["seed"] = "unused_root", "default", 0
    return cfg


def test_config_keys_are_generator_arguments():
    cfg = _resolved_config()
    assert cfg.pop("_target_") == "src.sim.lgpr.dataset.generate_dataset"
    cfg.pop("_convert_", None)
    params = inspect.signature(generate_dataset).parameters
    assert set(cfg) <= set(params)
    assert {"root", "size", "seed", "workers", "overwrite"} <= set(cfg)


def test_config_values_are_the_dataclass_defaults():
    cfg = _resolved_config()
    built = WorldParams.build(size="default", seed=0, **{k: cfg[k] for k in (
        "subsurface", "radar", "weather", "calibration", "vehicle", "sensors", "routes", "catalogue")},
        batch_frames=cfg["batch_frames"])
    assert built.as_json() == WorldParams.build().as_json()
    # and the config lists every parameter of every group
    defaults = WorldParams.build().as_json()
    for group in ("subsurface", "radar", "weather", "calibration", "vehicle", "sensors", "routes", "catalogue"):
        assert set(cfg[group]) == set(defaults[group]), group


def test_config_commented_line_by_line():
    """Every parameter line of the world config names its source (thesis section or 'ours')."""
    for line in CONFIG.read_text().splitlines():
        s = line.strip()
        if not s or s.startswith("#") or s.startswith("_") or s.endswith(":") or ":" not in s:
            continue
        if line.startswith(" "):
            assert "#" in s and ("ours" in s or "thesis" in s or "derived" in s or "equals" in s or "empty" in s), line


def test_unknown_parameter_is_a_clear_error():
    with pytest.raises(ValueError, match="world.radar.*unknown.*wavelet_mhz"):
        WorldParams.build(radar={"wavelet_mhz": 200})
