"""Known-answer tests of the benchmark challenges' map/target selection (thesis 6.3)."""

import pytest

from src.data.grounded.challenges import localization_in_weather_pairs, multilane_mapping_pairs
from src.data.grounded.layout import RunInfo


def _run(run_id, route, weather, lane="right", direction=1):
    return RunInfo(run_id, "2026-01-01", "rural", route, weather, direction, lane, 0.3, 30.0)


RUNS = [
    _run(1, 1, "clear"), _run(2, 1, "clear"), _run(3, 1, "rain"), _run(4, 1, "snow"),
    _run(5, 1, "rain", direction=-1),  # no clear map in that direction
    _run(6, 2, "clear", lane="left"), _run(7, 2, "clear", lane="center"), _run(8, 2, "clear", lane="right"),
    _run(9, 2, "clear", lane="changing"), _run(10, 3, "snow"),
]


def test_weather_pairs_use_clear_maps_of_same_route_lane_direction():
    pairs = {p.target.run_id: [m.run_id for m in p.maps] for p in localization_in_weather_pairs(RUNS)}
    assert pairs[3] == [1, 2] and pairs[4] == [1, 2]
    assert pairs[1] == [2] and pairs[2] == [1]  # clear reference: the other clear run
    assert 5 not in pairs and 10 not in pairs and 9 not in pairs  # no map / changing lane
    only_rain = localization_in_weather_pairs(RUNS, target_weathers=["rain"])
    assert [p.target.run_id for p in only_rain] == [3]


def test_weather_pairs_reject_unknown_weather():
    with pytest.raises(ValueError, match="target_weathers"):
        localization_in_weather_pairs(RUNS, target_weathers=["fog"])


def test_multilane_pairs_map_from_left_center_right_only():
    pairs = multilane_mapping_pairs(RUNS)
    assert len(pairs) == 1 and pairs[0].target.run_id == 9
    assert [m.run_id for m in pairs[0].maps] == [6, 7, 8]
