"""Fault cases of the estimates CSV (``timestamp,x,y,yaw``): its writer
(src/runtime/lgpr/correlation.py ``write_estimates_csv``, atomic) and its reader
(src/evaluation/grounded.py ``read_estimates_csv``, what ``evaluate.py benchmark.estimator=files``
scores, thesis 6.3). A file cut mid-row, ragged, non-numeric, NaN, absurd or non-increasing is
refused with ``GroundedFormatError`` naming the file, the line and the column; a writer killed
mid-write leaves the old file whole."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import numpy as np

from tests.faults.fuzz import fuzz_cases
from tests.faults.harness import Case

C = "estimates_csv"
NAME = "run_0003.csv"


def estimates(n: int = 40, seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    t = 100.0 + 0.1 * np.arange(n)
    return {"timestamp": t, "x": 330000.0 + rng.normal(0, 5, n), "y": 4690000.0 + rng.normal(0, 5, n),
            "yaw": rng.uniform(-3, 3, n), "ok": rng.random(n) < 0.8}


def write(tmp: Path, n: int = 40) -> Path:
    from src.runtime.lgpr.correlation import write_estimates_csv

    path = tmp / NAME
    write_estimates_csv(estimates(n), path)
    return path


def read(path: Path):
    from src.evaluation.grounded import read_estimates_csv

    t, rows = read_estimates_csv(path)
    return {"timestamp": t, "rows": rows}


def _with(text_edit=None, raw: bytes | None = None):
    def run(tmp: Path):
        path = write(tmp)
        if raw is not None:
            path.write_bytes(raw)
        else:
            path.write_bytes(text_edit(path.read_bytes()))
        return read(path)
    return run


def _line(k: int, new: bytes):
    """Replace line k (0 = the header) of the file."""
    def edit(data: bytes) -> bytes:
        lines = data.split(b"\n")
        lines[k] = new
        return b"\n".join(lines)
    return edit


def _roundtrip(tmp: Path):
    from src.runtime.lgpr.correlation import write_estimates_csv

    est = estimates()
    path = tmp / NAME
    write_estimates_csv(est, path, only_fixes=True)
    out = read(path)
    keep = est["ok"]
    np.testing.assert_allclose(out["timestamp"], est["timestamp"][keep], atol=1e-6)
    np.testing.assert_allclose(out["rows"], np.stack([est[k][keep] for k in ("x", "y", "yaw")], 1), atol=1e-6)
    return out


def _killed_mid_write(tmp: Path):
    """Fork a child that rewrites the file with many rows, SIGKILL it mid-write: the path must hold
    the old file whole (or, if the child finished first, the whole new one), never a prefix."""
    path = write(tmp, n=40)
    old = path.read_bytes()
    pid = os.fork()
    if pid == 0:  # the child: a long write, then exit without cleanup
        try:
            from src.runtime.lgpr.correlation import write_estimates_csv

            write_estimates_csv(estimates(400_000, seed=1), path)
        finally:
            os._exit(0)
    time.sleep(0.15)
    os.kill(pid, signal.SIGKILL)
    os.waitpid(pid, 0)
    out = read(path)
    return {"old": path.read_bytes() == old, "n": len(out["timestamp"])}


def _killed_check(r):
    assert r["old"] and r["n"] == 40 or r["n"] == 400_000, r
    return True


def _same_rows(result, reference):
    assert len(result["timestamp"]) == len(reference["timestamp"]), \
        f"{len(result['timestamp'])} rows, expected {len(reference['timestamp'])} (silently shorter)"
    assert np.isfinite(result["rows"]).all() and np.isfinite(result["timestamp"]).all()
    return True


def cases() -> list[Case]:
    F9 = "write_estimates_csv writes straight to its final path. Killed mid-write, it left a file that " \
         "the benchmark's reader read as 165,366 of 3,000,000 rows"
    header = b"timestamp,x,y,yaw\n"
    return [
        Case(C, "writer_roundtrip_only_fixes", _roundtrip, "safe", lambda r: len(r["timestamp"]) > 0,
             finding="control: what the writer writes the reader reads"),
        Case(C, "writer_killed_mid_write", _killed_mid_write, "safe", _killed_check, finding=F9, timeout_s=20),
        Case(C, "cut_mid_row", _with(lambda d: d[:len(d) // 2 + 7]), mentions=(NAME, "cut mid-row"), finding=F9),
        Case(C, "cut_mid_number_of_last_row", _with(lambda d: d[:-3]), mentions=(NAME, "cut mid-row", ":41"), finding=F9),
        Case(C, "cut_after_a_comma", _with(lambda d: d[:d.rindex(b",")+1]), mentions=(NAME, "cut mid-row"), finding=F9),
        Case(C, "ragged_row", _with(_line(5, b"100.4,1.0,2.0")), mentions=(NAME, ":6"), finding="a malformed row"),
        Case(C, "non_numeric_value", _with(_line(7, b"100.6,abc,4690000.0,0.1")), mentions=(NAME, ":8", "x"),
             finding="a malformed row"),
        Case(C, "nan_x", _with(_line(3, b"100.2,nan,4690000.0,0.1")), mentions=(NAME, ":4", "'x'"),
             finding="impossible values accepted silently"),
        Case(C, "y_1e300", _with(_line(3, b"100.2,330000.0,1e300,0.1")), mentions=(NAME, ":4", "'y'"),
             finding="impossible values accepted silently"),
        Case(C, "inf_yaw", _with(_line(9, b"100.8,330000.0,4690000.0,inf")), mentions=(NAME, ":10", "'yaw'"),
             finding="impossible values accepted silently"),
        Case(C, "timestamps_backwards", _with(_line(10, b"1.0,330000.0,4690000.0,0.1")),
             mentions=(NAME, ":11", "timestamp"), finding="impossible values accepted silently"),
        Case(C, "header_without_yaw", _with(_line(0, b"timestamp,x,y,heading")), mentions=(NAME, "yaw"),
             finding="a malformed header"),
        Case(C, "empty_file", _with(raw=b""), mentions=(NAME, "empty"), finding="an empty file"),
        Case(C, "header_only", _with(raw=header), mentions=(NAME, "no estimate rows"), finding="no rows"),
        Case(C, "non_utf8_bytes", _with(raw=b"\xff\xfe\x00t\x00i\nm\xe9,\x80\n"), mentions=(NAME,),
             finding="Non-UTF8 bytes raise UnicodeDecodeError"),
        Case(C, "directory_in_place", lambda tmp: read(Path(tmp)), mentions=("directory",),
             finding="a directory in place of a file raises IsADirectoryError"),
        Case(C, "file_missing", lambda tmp: read(tmp / NAME), mentions=(NAME, "missing"), finding="a missing file"),
        *fuzz_cases(C, "fuzzed", write, read, _same_rows, seed=3, n_flips=8, n_truncations=6),
    ]
