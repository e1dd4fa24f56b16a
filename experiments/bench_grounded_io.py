"""Speed of the GROUNDED data layer I/O (thesis 6.4; medians and ratios:
ARCHITECTURE.md, Tests and experiments).

Writes a small synthetic run (default 2,000 LGPR frames, both .gpr and .gmr) to a temp dir with
``GroundedWriter``, packs it, then measures in one process:
  (a) random-access single-frame reads from the packed memory map,
  (b) random-access single-frame reads of the per-frame CSV files through ``RunReader``,
and reports the medians over repeats and the ratio (a)/(b), plus the writer and packer rates.
Both reads hit the OS page cache (the files were just written): this compares parsing and
access cost, not disk speed.

Usage: python experiments/bench_grounded_io.py [--frames 2000] [--repeats 5]
Writes experiments/results/bench_grounded_io.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from src.data.grounded import layout  # noqa: E402
from src.data.grounded.layout import RunInfo  # noqa: E402
from src.data.grounded.packer import pack_run  # noqa: E402
from src.data.grounded.reader import GroundedDataset  # noqa: E402
from src.data.grounded.writer import GroundedWriter  # noqa: E402
from src.geometry.rotations import quat_from_rpy  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results" / "bench_grounded_io.json"


def write_dataset(root: Path, n_frames: int, rng) -> float:
    """Write one run; return the writer's rate in frames/s (each frame = one .gpr + one .gmr file)."""
    t0 = 1.6e9
    t_lgpr = t0 + 0.1 + np.arange(n_frames) / 126.0
    t_gps = t0 + np.arange(0.0, t_lgpr[-1] - t0 + 0.2, 0.01)
    yaw = 0.1 * (t_gps - t0)
    gps = np.zeros((len(t_gps), len(layout.GPS_COLUMNS)))
    gps[:, 0] = t_gps
    gps[:, 4] = 330_000.0 + 10.0 * (t_gps - t0)
    gps[:, 5] = 4_710_000.0
    gps[:, 7:11] = quat_from_rpy(0 * yaw, 0 * yaw, yaw)
    raw = rng.integers(-128, 128, size=(n_frames,) + layout.FRAME_SHAPE).astype(np.int8)
    gmr = (raw // 2).astype(np.int8)
    info = RunInfo(1, "2021-01-01", "rural", 1, "clear", 1, "right", 0.1, float(t_lgpr[-1] - t0))
    w = GroundedWriter(root)
    start = time.perf_counter()
    with w.open_run(info) as run:
        for s in range(0, n_frames, 1024):  # chunks, as a simulator would stream them
            sl = slice(s, s + 1024)
            run.write_lgpr(np.arange(n_frames)[sl], t_lgpr[sl], raw[sl], gmr[sl])
        run.write_gps(gps)
        run.write_encoder(np.column_stack([t_gps, t_gps, t_gps]))
    elapsed = time.perf_counter() - start
    w.write_runs_csv([info])
    return n_frames / elapsed


def timed(fn, repeats: int) -> list[float]:
    out = []
    for _ in range(repeats):
        start = time.perf_counter()
        n = fn()
        out.append(n / (time.perf_counter() - start))
    return out


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--csv-reads", type=int, default=500, help="CSV frames read per repeat")
    ap.add_argument("--packed-reads", type=int, default=20000, help="packed frames read per repeat")
    ap.add_argument("--out", type=Path, default=RESULTS)
    args = ap.parse_args(argv)
    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory(prefix="bench_grounded_") as tmp:
        root = Path(tmp) / "ds"
        write_rate = write_dataset(root, args.frames, rng)
        ds = GroundedDataset(root)
        start = time.perf_counter()
        packed = pack_run(ds, 1, Path(tmp) / "pack", kinds=("gmr",))
        pack_rate = args.frames / (time.perf_counter() - start)
        frames = packed.frames("gmr")
        run = ds.run(1)
        ids = run.lgpr_index()["frame_id"].astype(np.int64)

        def packed_reads() -> int:
            sink = 0
            for i in rng.integers(0, len(frames), args.packed_reads).tolist():
                sink += int(np.array(frames[i])[0, 0])  # materialise the frame
            return args.packed_reads

        def csv_reads() -> int:
            for i in rng.integers(0, len(ids), args.csv_reads).tolist():
                run.lgpr_frame(int(ids[i]))
            return args.csv_reads

        check = rng.integers(0, len(ids), 50)
        assert all(np.array_equal(frames[i], run.lgpr_frame(int(ids[i]))) for i in check)
        packed_rates = timed(packed_reads, args.repeats)
        csv_rates = timed(csv_reads, args.repeats)
    med_packed, med_csv = statistics.median(packed_rates), statistics.median(csv_rates)
    result = {
        "frames": args.frames,
        "repeats": args.repeats,
        "writer_frames_per_s": write_rate,
        "writer_files_per_s": 2 * write_rate,
        "pack_frames_per_s": pack_rate,
        "packed_random_read_frames_per_s": {"median": med_packed, "all": packed_rates},
        "csv_random_read_frames_per_s": {"median": med_csv, "all": csv_rates},
        "ratio_packed_over_csv": med_packed / med_csv,
        "goal_packed_frames_per_s": 100_000,
        "goal_met": med_packed >= 100_000,
        "env": {"python": platform.python_version(), "numpy": np.__version__, "cpus": os.cpu_count(),
                "machine": platform.machine()},
    }
    rows = [
        ("writer (frame = .gpr + .gmr)", f"{write_rate:,.0f} frames/s"),
        ("packer (gmr)", f"{pack_rate:,.0f} frames/s"),
        ("(a) packed random read, median", f"{med_packed:,.0f} frames/s"),
        ("(b) CSV random read, median", f"{med_csv:,.0f} frames/s"),
        ("ratio (a)/(b)", f"{med_packed / med_csv:,.1f}x"),
    ]
    width = max(len(r[0]) for r in rows)
    print(f"GROUNDED I/O, {args.frames} frames, {args.repeats} repeats")
    for name, value in rows:
        print(f"  {name:<{width}}  {value:>20}")
    print(f"  goal >= 100,000 frames/s packed: {'met' if result['goal_met'] else 'NOT met'}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    return result


if __name__ == "__main__":
    main()
