"""Fuzzed files for the fault suite: random byte flips and truncations of a well-formed file.

A reader fed a damaged file must either refuse it with a project error or return a result that
is still whole and finite (a flipped digit can leave a valid file). It must never hang, raise a
bare Python exception, or return a silently shorter or NaN result.

``fuzz_cases`` makes a fixed, seeded set of such cases (counted by the report); ``mutations`` is
the hypothesis strategy for the property tests (``tests/faults/test_fuzz_*.py``); both go through
``mutated_case``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from tests.faults.harness import Case, classify

# The hypothesis tests draw the same examples on every run of the test command, so that a failure
# there is reproducible and never a flake; ``MAPLITE_FUZZ=explore`` draws new random ones.
FIXED_EXAMPLES = os.environ.get("MAPLITE_FUZZ") != "explore"


@dataclass(frozen=True)
class Mutation:
    """Byte flips (offset as a fraction of the file size, new byte) and an optional truncation fraction."""
    flips: tuple[tuple[float, int], ...] = ()
    truncate: float | None = None

    def apply(self, data: bytes) -> bytes:
        buf = bytearray(data)
        for frac, value in self.flips:
            if buf:
                i = min(int(frac * len(buf)), len(buf) - 1)
                buf[i] = value if value != buf[i] else (value + 1) % 256
        if self.truncate is not None:
            buf = buf[: int(self.truncate * len(buf))]
        return bytes(buf)

    def describe(self) -> str:
        parts = [f"flip@{f:.3f}={v}" for f, v in self.flips]
        if self.truncate is not None:
            parts.append(f"truncate@{self.truncate:.3f}")
        return ",".join(parts) or "identity"


def mutated_case(component: str, name: str, build: Callable[[Path], Path], read: Callable[[Path], Any],
                 check: Callable[[Any, Any], Any], mutation: Mutation, **case_kw) -> Case:
    """A case that builds the pristine file with ``build(tmp)`` (returns its path), reads it once for
    the reference answer, damages it by ``mutation`` and reads it again. ``check(result, reference)``
    says whether a returned result is still whole and finite."""
    holder: dict = {}

    def run(tmp: Path):
        path = build(tmp)
        holder["reference"] = read(path)
        path.write_bytes(mutation.apply(path.read_bytes()))
        return read(path)

    def verdict(result):
        return check(result, holder["reference"])

    return Case(component, f"{name}[{mutation.describe()}]", run, expect="any", check=verdict,
                finding="fuzzed file", **case_kw)


def seeded_mutations(seed: int, n_flips: int = 6, n_truncations: int = 4, max_flips: int = 3) -> list[Mutation]:
    """A fixed list of mutations: ``n_flips`` with 1..max_flips flipped bytes, ``n_truncations`` cuts."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n_flips):
        k = int(rng.integers(1, max_flips + 1))
        out.append(Mutation(tuple((float(rng.random()), int(rng.integers(0, 256))) for _ in range(k))))
    for _ in range(n_truncations):
        out.append(Mutation(truncate=float(rng.uniform(0.05, 0.98))))
    return out


def fuzz_cases(component: str, name: str, build, read, check, seed: int = 0, **kw) -> list[Case]:
    """``seeded_mutations(seed)`` as cases (see ``mutated_case``)."""
    n = {k: kw.pop(k) for k in ("n_flips", "n_truncations", "max_flips") if k in kw}
    return [mutated_case(component, name, build, read, check, m, **kw) for m in seeded_mutations(seed, **n)]


def assert_survives(case: Case) -> None:
    """The hypothesis tests' one assertion: a fuzzed case ends in a clear error or a checked safe result."""
    outcome = classify(case)
    assert outcome.kind in ("clear_error", "safe"), f"{case.id}: {outcome.kind}: {outcome.detail}"


def mutations():
    """Hypothesis strategy over ``Mutation``s (1 to 4 flips, half of them with a truncation)."""
    from hypothesis import strategies as st

    flip = st.tuples(st.floats(0.0, 1.0, exclude_max=True), st.integers(0, 255))
    return st.builds(Mutation, flips=st.lists(flip, min_size=0, max_size=4).map(tuple),
                     truncate=st.one_of(st.none(), st.floats(0.0, 1.0, exclude_max=True)))


# ---- checks for common result shapes -----------------------------------------------------------
def same_finite_arrays(result, reference) -> None:
    """``result`` has the reference's structure: equal array shapes, all finite where the reference is."""
    def walk(a, b, where):
        if isinstance(b, dict):
            assert isinstance(a, dict) and a.keys() == b.keys(), f"{where}: keys {list(a)} != {list(b)}"
            for k in b:
                walk(a[k], b[k], f"{where}.{k}")
        elif isinstance(b, (list, tuple)) and not (b and isinstance(b[0], (int, float))):
            assert len(a) == len(b), f"{where}: length {len(a)} != {len(b)}"
            for i, (x, y) in enumerate(zip(a, b)):
                walk(x, y, f"{where}[{i}]")
        elif isinstance(b, np.ndarray) or isinstance(b, (list, tuple)):
            a_arr, b_arr = np.asarray(a), np.asarray(b)
            assert a_arr.shape == b_arr.shape, f"{where}: shape {a_arr.shape} != {b_arr.shape}"
            if b_arr.dtype.kind == "f":
                assert np.isfinite(a_arr[np.isfinite(b_arr)]).all(), f"{where}: non-finite values"
    walk(result, reference, "result")
