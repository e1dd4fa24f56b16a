"""Formats, readers, writers and datamodules (ARCHITECTURE.md "Layers").

Kept free of torch at import time: datamodules that need torch live in their own modules.
"""
