"""Formats, readers, writers and datamodules (SPEC section 2).

Kept free of torch at import time: datamodules that need torch live in their own modules.
"""
