"""The fault harness names each outcome correctly (a harness that cannot see a hang proves nothing)."""

import time

import numpy as np

from src.data.grounded.errors import GroundedFormatError
from tests.faults.fuzz import Mutation, same_finite_arrays
from tests.faults.harness import Case, classify
from tests.faults.report import run_forked


def _raise(exc):
    def run(tmp):
        raise exc
    return run


def test_outcomes_in_process():
    err = GroundedFormatError("runs.csv", "bad length", field="length")
    assert classify(Case("t", "clear", _raise(err), mentions=("runs.csv", "length"))).kind == "clear_error"
    assert classify(Case("t", "unnamed", _raise(err), mentions=("frames.csv",))).kind == "generic"
    assert classify(Case("t", "bare", _raise(KeyError("gpr")))).kind == "generic"
    assert classify(Case("t", "silent", lambda tmp: 1.0)).kind == "silent"
    assert classify(Case("t", "safe", lambda tmp: 1.0, expect="safe", check=lambda r: r == 1.0)).kind == "safe"
    assert classify(Case("t", "bad", lambda tmp: np.nan, expect="safe", check=lambda r: np.isfinite(r))).kind == "silent"


def test_hang_is_seen_even_when_the_code_catches_exceptions():
    def stubborn(tmp):
        while True:
            try:
                time.sleep(0.01)
            except Exception:  # noqa: BLE001 - the timeout must not be swallowed
                pass
    assert classify(Case("t", "hang", stubborn, timeout_s=0.2)).kind == "hang"


def test_forked_run_sees_crash_and_answer():
    import os
    assert run_forked(Case("t", "crash", lambda tmp: os.kill(os.getpid(), 9), timeout_s=2)).kind == "crash"
    assert run_forked(Case("t", "bare", _raise(IndexError("x")))).kind == "generic"


def test_mutation_flips_and_truncates():
    data = bytes(range(100))
    out = Mutation(flips=((0.5, 7),), truncate=0.5).apply(data)
    assert len(out) == 50 and out[:50] != data[:50] or out[50:] == b""
    assert Mutation(flips=((0.0, 0),)).apply(b"\x00\x01")[0] != 0     # a flip always changes the byte
    same_finite_arrays({"a": np.ones(3)}, {"a": np.zeros(3)})
