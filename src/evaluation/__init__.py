"""Offline evaluation: one module per thesis table or figure (ARCHITECTURE.md, "Evaluation").

Each benchmark config in ``configs/benchmark/`` names its entry function here with ``_target_``."""
