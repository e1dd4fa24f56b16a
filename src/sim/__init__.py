"""Synthetic worlds that write the real on-disk formats (ARCHITECTURE.md "Data flow")."""
