"""Every fault case gives its expected outcome: a clear project error, or a checked safe behaviour."""

import pytest

from tests.faults.harness import all_cases, classify

CASES = all_cases()


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_fault_case(case, tmp_path):
    missing = case.missing()
    if missing:
        pytest.skip(f"fixture missing: {missing[0]}")
    outcome = classify(case, tmp_path)
    assert outcome.kind in case.expected_outcomes, f"{case.id} ({case.finding}): {outcome.kind}: {outcome.detail}"
