"""Fault cases and their outcomes: one bad input or fault, run under a time limit, named by what happened.

A ``Case`` feeds one component one bad input (a broken file, a NaN measurement, a model whose
graph does not match its metadata, a process killed mid-write) and says what a correct answer is:

- ``expect="error"``: the component must refuse with a project error (``MapliteError``) whose
  message contains every string of ``mentions`` (the file, the field);
- ``expect="safe"``: it must return, and ``check(result)`` must hold (a defined safe behaviour:
  ``ok=False``, a status that says why, the old file intact, ...);
- ``expect="any"``: either of the two (fuzzed files: a flipped digit may still be a valid file,
  but then ``check`` must find the result whole and finite).

``classify`` runs a case and names its outcome, one of ``OUTCOMES``:

    clear_error  a MapliteError naming what it should        safe    returned and passed its check
    generic      any other exception, or an unclear message  silent  returned something that fails the check
    hang         still running at the time limit            crash   the process died (report only)

Case modules are ``tests/faults/cases_*.py``; each has ``cases() -> list[Case]``.
``tests/faults/test_fault_cases.py`` asserts every case's expected outcome;
``python -m tests.faults.report`` counts them into ``experiments/results/faults.json``.
"""

from __future__ import annotations

import importlib
import pkgutil
import signal
import tempfile
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from src.utils.errors import MapliteError

OUTCOMES = ("clear_error", "safe", "generic", "silent", "hang", "crash")
DEFAULT_TIMEOUT_S = 10.0


class CaseTimeout(BaseException):
    """Raised by the alarm inside a case that ran past its limit (a BaseException: ``except Exception`` cannot swallow it)."""


@dataclass(frozen=True)
class Case:
    """One fault fed to one component.

    ``run(tmp)`` gets a fresh empty directory for the files it builds and returns the component's
    answer. ``check(result)`` returns True (or None) when a returned answer is a correct, safe
    behaviour; False, or an AssertionError with a message, when it is garbage.
    ``needs``: files that must exist (real fixtures); the case is skipped without them.
    """
    component: str
    name: str
    run: Callable[[Path], Any]
    expect: str = "error"
    check: Callable[[Any], Any] | None = None
    mentions: tuple[str, ...] = ()
    finding: str = ""
    timeout_s: float = DEFAULT_TIMEOUT_S
    needs: tuple[Path, ...] = ()

    def __post_init__(self):
        if self.expect not in ("error", "safe", "any"):
            raise ValueError(f"case {self.id}: expect={self.expect!r}; expected 'error', 'safe' or 'any'")
        if self.expect != "error" and self.check is None:
            raise ValueError(f"case {self.id}: a 'safe' case needs a check")

    @property
    def id(self) -> str:
        return f"{self.component}/{self.name}"

    @property
    def expected_outcomes(self) -> tuple[str, ...]:
        return {"error": ("clear_error",), "safe": ("safe",), "any": ("clear_error", "safe")}[self.expect]

    def missing(self) -> list[Path]:
        return [p for p in self.needs if not Path(p).exists()]


@dataclass
class Outcome:
    kind: str
    detail: str = ""
    seconds: float = 0.0
    extra: dict = field(default_factory=dict)


def _alarm(signum, frame):
    raise CaseTimeout()


def classify(case: Case, tmp: Path | None = None) -> Outcome:
    """Run ``case`` in this process under its time limit (SIGALRM) and name the outcome."""
    import time

    own_tmp = None
    if tmp is None:
        own_tmp = tempfile.TemporaryDirectory(prefix="fault-")
        tmp = Path(own_tmp.name)
    old = signal.signal(signal.SIGALRM, _alarm)
    signal.setitimer(signal.ITIMER_REAL, case.timeout_s)
    t0 = time.perf_counter()
    try:
        try:
            result = case.run(Path(tmp))
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0)
        seconds = time.perf_counter() - t0
    except CaseTimeout:
        return Outcome("hang", f"no answer in {case.timeout_s:g} s", time.perf_counter() - t0)
    except MapliteError as err:
        msg = str(err)
        missing = [m for m in case.mentions if m not in msg]
        if missing:
            return Outcome("generic", f"{type(err).__name__}: {msg!r} does not name {missing}",
                           time.perf_counter() - t0)
        return Outcome("clear_error", f"{type(err).__name__}: {msg}", time.perf_counter() - t0)
    except Exception as err:  # noqa: BLE001 - the point is to name whatever escaped
        tb = traceback.format_exception(type(err), err, err.__traceback__)[-3:]
        return Outcome("generic", f"{type(err).__name__}: {err}\n{''.join(tb)}", time.perf_counter() - t0)
    finally:
        signal.signal(signal.SIGALRM, old)
        if own_tmp is not None:
            own_tmp.cleanup()
    if case.check is None:
        return Outcome("silent", f"returned {_short(result)} instead of refusing", seconds)
    try:
        verdict = case.check(result)
    except AssertionError as err:
        return Outcome("silent", f"check failed: {err}; returned {_short(result)}", seconds)
    if verdict is not None and not verdict:
        return Outcome("silent", f"check failed; returned {_short(result)}", seconds)
    return Outcome("safe", "", seconds)


def _short(value, limit: int = 200) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[:limit] + "..."


def case_modules():
    """The ``tests.faults.cases_*`` modules, by name."""
    import tests.faults as pkg

    names = sorted(m.name for m in pkgutil.iter_modules(pkg.__path__) if m.name.startswith("cases_"))
    return [importlib.import_module(f"tests.faults.{n}") for n in names]


def all_cases() -> list[Case]:
    """Every case of every case module; ids must be unique."""
    cases: list[Case] = []
    for module in case_modules():
        cases.extend(module.cases())
    seen: set[str] = set()
    for c in cases:
        if c.id in seen:
            raise ValueError(f"duplicate fault case id {c.id}")
        seen.add(c.id)
    return cases
