"""The fault suite's summary: every case run in its own forked process, counted by outcome.

    python -m tests.faults.report [--out experiments/results/faults.json] [--component NAME]

Each case runs in a child process (so a hard hang or a crash of native code is seen as such):
``hang`` when the child outlives the case's limit by 5 s, ``crash`` when it dies by a signal or
without an answer. Prints a table per component and writes the counts to ``--out``:
``{"cases", "totals": {clear_error, safe, generic, silent, hang, crash}, "components": {...},
"unexpected": [...], "skipped": [...]}``. Exit status 1 when any case missed its expected outcome.
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import select
import signal
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

from tests.faults.harness import OUTCOMES, Case, Outcome, all_cases, classify
from tests.helpers.paths import ROOT

GRACE_S = 5.0


def run_forked(case: Case) -> Outcome:
    """``classify(case)`` in a forked child; the parent enforces the limit and sees crashes."""
    read_fd, write_fd = os.pipe()
    t0 = time.perf_counter()
    pid = os.fork()
    if pid == 0:  # child
        os.close(read_fd)
        try:
            with tempfile.TemporaryDirectory(prefix="fault-") as tmp:
                outcome = classify(case, Path(tmp))
            payload = pickle.dumps((outcome.kind, outcome.detail, outcome.seconds))
        except BaseException as err:  # noqa: BLE001
            payload = pickle.dumps(("generic", f"harness: {type(err).__name__}: {err}", 0.0))
        with os.fdopen(write_fd, "wb") as fh:
            fh.write(payload)
        os._exit(0)
    os.close(write_fd)
    chunks = []
    deadline = t0 + case.timeout_s + GRACE_S
    with os.fdopen(read_fd, "rb") as fh:
        while True:
            left = deadline - time.perf_counter()
            if left <= 0:
                os.kill(pid, signal.SIGKILL)
                os.waitpid(pid, 0)
                return Outcome("hang", f"child still running after {case.timeout_s + GRACE_S:g} s",
                               time.perf_counter() - t0)
            ready, _, _ = select.select([fh], [], [], left)
            if ready:
                chunk = os.read(fh.fileno(), 1 << 16)
                if not chunk:
                    break
                chunks.append(chunk)
    _, status = os.waitpid(pid, 0)
    if os.WIFSIGNALED(status) or not chunks:
        how = f"signal {os.WTERMSIG(status)}" if os.WIFSIGNALED(status) else f"exit {os.WEXITSTATUS(status)}"
        return Outcome("crash", f"child died ({how}) without an answer", time.perf_counter() - t0)
    kind, detail, seconds = pickle.loads(b"".join(chunks))
    return Outcome(kind, detail, seconds)


def summarise(results: list[tuple[Case, Outcome]], skipped: list[tuple[Case, str]]) -> dict:
    totals = Counter({k: 0 for k in OUTCOMES})
    components: dict[str, Counter] = {}
    unexpected = []
    for case, outcome in results:
        totals[outcome.kind] += 1
        components.setdefault(case.component, Counter({k: 0 for k in OUTCOMES}))[outcome.kind] += 1
        if outcome.kind not in case.expected_outcomes:
            unexpected.append({"case": case.id, "finding": case.finding, "expected": "/".join(case.expected_outcomes),
                               "outcome": outcome.kind, "detail": outcome.detail[:500]})
    return {
        "command": "python -m tests.faults.report",
        "cases": len(results),
        "totals": dict(totals),
        "components": {name: {"cases": sum(c.values()), **dict(c)} for name, c in sorted(components.items())},
        "unexpected": unexpected,
        "skipped": [{"case": c.id, "reason": why} for c, why in skipped],
    }


def print_table(summary: dict) -> None:
    try:
        from rich.console import Console
        from rich.table import Table
    except ImportError:  # pragma: no cover - rich is a project dependency
        print(json.dumps(summary, indent=2))
        return
    table = Table(title=f"fault suite: {summary['cases']} cases")
    table.add_column("component", no_wrap=True)
    table.add_column("cases", justify="right")
    for k in OUTCOMES:
        table.add_column(k, justify="right")
    for name, counts in summary["components"].items():
        table.add_row(name, str(counts["cases"]), *(str(counts[k]) for k in OUTCOMES))
    table.add_row("total", str(summary["cases"]), *(str(summary["totals"][k]) for k in OUTCOMES), style="bold")
    console = Console()
    console.print(table)
    for u in summary["unexpected"]:
        console.print(f"[red]unexpected[/red] {u['case']}: {u['outcome']} (expected {u['expected']}): {u['detail']}")
    if summary["skipped"]:
        console.print(f"{len(summary['skipped'])} skipped (fixture missing)")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(ROOT / "experiments" / "results" / "faults.json"))
    parser.add_argument("--component", action="append", help="only these components (repeatable)")
    args = parser.parse_args(argv)
    cases = [c for c in all_cases() if not args.component or c.component in args.component]
    results, skipped = [], []
    t0 = last = time.perf_counter()
    for i, case in enumerate(cases, 1):
        missing = case.missing()
        if missing:
            skipped.append((case, f"fixture missing: {missing[0]}"))
            continue
        results.append((case, run_forked(case)))
        now = time.perf_counter()
        if now - last >= 30 or (i == len(cases) and not sys.stdout.isatty()):
            rate = i / (now - t0)
            print(f"[faults] {i}/{len(cases)} cases, {rate:.1f}/s, ~{(len(cases) - i) / rate:.0f} s left", flush=True)
            last = now
    summary = summarise(results, skipped)
    summary["seconds"] = round(time.perf_counter() - t0, 1)
    print_table(summary)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    from src.utils.atomic import atomic_write_text

    atomic_write_text(out, json.dumps(summary, indent=2) + "\n")
    print(f"wrote {out.relative_to(ROOT) if out.is_relative_to(ROOT) else out}")
    return 1 if summary["unexpected"] else 0


if __name__ == "__main__":
    sys.exit(main())
