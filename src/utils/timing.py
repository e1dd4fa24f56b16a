"""Median timings for the `experiments/bench_*.py` benchmarks (speed is measured there, never asserted)."""

from __future__ import annotations

import statistics
import time


def median_time(fn, repeats: int) -> tuple[float, float]:
    """(median wall-clock seconds, median process CPU seconds) of ``fn()`` over ``repeats`` calls
    after one warm-up call. CPU time is the cost without the wait for a core on a shared machine;
    wall time is what the car would see under that load."""
    fn()
    wall, cpu = [], []
    for _ in range(repeats):
        start, start_cpu = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - start)
        cpu.append(time.process_time() - start_cpu)
    return statistics.median(wall), statistics.median(cpu)
