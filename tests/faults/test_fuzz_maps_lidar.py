"""Random byte flips and truncations of a real SemanticKITTI scan and of OSM, CommonRoad and Lanelet2
map files never give a bare exception, a hang or a silently broken result (ARCHITECTURE.md
"Errors and safety"). What "whole" means for each reader is said in its case module:
tests/faults/cases_semantickitti.py, cases_osm.py, cases_commonroad.py."""

from __future__ import annotations

import pytest
from hypothesis import given, settings

from tests.faults import cases_commonroad, cases_lanelet2, cases_osm, cases_semantickitti
from tests.faults.fuzz import FIXED_EXAMPLES, assert_survives, mutated_case, mutations



def _need(*paths):
    missing = [p for p in paths if not p.is_file()]
    if missing:
        pytest.skip(f"real fixture missing: {missing[0]}")




@settings(max_examples=25, deadline=None, derandomize=FIXED_EXAMPLES)
@given(mutation=mutations())
def test_fuzzed_real_scan(mutation):
    _need(cases_semantickitti.REAL_BIN, cases_semantickitti.REAL_LABEL)
    assert_survives(mutated_case("semantickitti", "hyp_bin", cases_semantickitti._copy(cases_semantickitti.REAL_BIN, "000000.bin"),
                            cases_semantickitti.read_real_pair, cases_semantickitti.whole_scan, mutation))


@settings(max_examples=25, deadline=None, derandomize=FIXED_EXAMPLES)
@given(mutation=mutations())
def test_fuzzed_small_osm(mutation):
    def build(tmp):
        text = cases_osm.osm_text({"highway": "residential", "lanes": "2", "maxspeed": "30 mph", "name": "Elm"})
        return cases_osm._write(tmp, text)
    assert_survives(mutated_case("osm_reader", "hyp_small", build, cases_osm._read, lambda r, ref: cases_osm.whole(r),
                            mutation))


@settings(max_examples=25, deadline=None, derandomize=FIXED_EXAMPLES)
@given(mutation=mutations())
def test_fuzzed_real_osm(mutation):
    _need(cases_osm.RURAL)
    assert_survives(mutated_case("osm_reader", "hyp_rural", cases_osm._fuzz_build(cases_osm.RURAL, "rural.osm"),
                            cases_osm._read, lambda r, ref: cases_osm.whole(r), mutation))


@settings(max_examples=25, deadline=None, derandomize=FIXED_EXAMPLES)
@given(mutation=mutations())
def test_fuzzed_small_commonroad(mutation):
    def build(tmp):
        return cases_commonroad._write(tmp, cases_commonroad.scenario())
    assert_survives(mutated_case("commonroad_reader", "hyp_small", build, cases_commonroad._read,
                            lambda r, ref: cases_commonroad.whole_map(r), mutation))


@settings(max_examples=25, deadline=None, derandomize=FIXED_EXAMPLES)
@given(mutation=mutations())
def test_fuzzed_small_lanelet2(mutation):
    def build(tmp):
        return cases_lanelet2._write(tmp, cases_lanelet2.ll2_text(one_way="no"))
    assert_survives(mutated_case("lanelet2_reader", "hyp_small", build, cases_lanelet2._read,
                            lambda r, ref: cases_commonroad.whole_map(r), mutation))
