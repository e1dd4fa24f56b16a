"""What the top-level entry points run; kept importable so tests can call them with composed configs."""
