"""Hypothesis byte flips and truncations of PCD scans (binary, binary_compressed, ASCII) and of a
packed GROUNDED store (its manifest, a frame array checked chunk by chunk, the pose table): the
readers refuse with a clear project error or return a result that is whole and finite, never a
bare exception, a hang, or a silently shorter or NaN result (the checks of the case modules'
fuzz targets, ``cases_pcd`` and ``cases_packed``)."""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings

from tests.faults import cases_packed, cases_pcd
from tests.faults.fuzz import FIXED_EXAMPLES, assert_survives, mutated_case, mutations

TARGETS = {**cases_pcd.FUZZ_TARGETS, **cases_packed.FUZZ_TARGETS}


@pytest.mark.parametrize("name", sorted(TARGETS))
@settings(max_examples=25, deadline=None, derandomize=FIXED_EXAMPLES, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(mutation=mutations())
def test_binary_reader_survives_fuzzing(name, mutation):
    component, build, read, check = TARGETS[name]
    assert_survives(mutated_case(component, f"hyp_{name}", build, read, check, mutation))
