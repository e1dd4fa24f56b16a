"""Hypothesis byte flips and truncations of a small written GROUNDED run's files (runs.csv, the
sensor CSVs, frames.csv, a .gmr frame, the calibration files) and of the real DZT line: the
readers refuse with a clear project error or return a result that is whole and finite, never a
bare exception, a hang or a silently shorter or NaN result (the checks are those of the case
modules' fuzz targets)."""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings

from tests.faults import cases_calibration, cases_dzt, cases_grounded_runs, cases_grounded_sensors
from tests.faults.fuzz import FIXED_EXAMPLES, assert_survives, mutated_case, mutations

TARGETS = {
    "runs_csv": (cases_grounded_runs.COMPONENT, cases_grounded_runs.fuzz_build, cases_grounded_runs.fuzz_read,
                 cases_grounded_runs.fuzz_check),
    **cases_grounded_sensors.FUZZ_TARGETS,
    **cases_calibration.FUZZ_TARGETS,
}


@pytest.mark.parametrize("name", sorted(TARGETS))
@settings(max_examples=25, deadline=None, derandomize=FIXED_EXAMPLES, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(mutation=mutations())
def test_grounded_reader_survives_fuzzing(name, mutation):
    component, build, read, check = TARGETS[name]
    assert_survives(mutated_case(component, f"hyp_{name}", build, read, check, mutation))


@pytest.mark.skipif(not cases_dzt.DZT.exists(), reason=f"real GPR fixture not found at {cases_dzt.DZT}")
@settings(max_examples=25, deadline=None, derandomize=FIXED_EXAMPLES)
@given(mutation=mutations())
def test_dzt_reader_survives_fuzzing(mutation):
    assert_survives(mutated_case("dzt", "hyp_real_line", cases_dzt.build, cases_dzt.read, cases_dzt.check, mutation))
