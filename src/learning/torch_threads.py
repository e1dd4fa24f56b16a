"""Run a block with a given number of torch intra-op threads, restoring the caller's afterwards.

Used by the evaluate.py benchmarks that time models on one thread (speed on one core) so that
an in-process caller (a test, a sweep) keeps its own setting.
"""

from __future__ import annotations

from contextlib import contextmanager

import torch


@contextmanager
def torch_threads(n: int):
    before = torch.get_num_threads()
    torch.set_num_threads(int(n))
    try:
        yield
    finally:
        torch.set_num_threads(before)
