"""Benchmark metrics, numpy only: GROUNDED Eq. 6.1 / 6.2 and 5.7.2, Table 3.1, Table 4.2.

Torch-free and below ``src.learning`` in the layering (ARCHITECTURE.md): training reports the same
numbers the benchmarks do."""
