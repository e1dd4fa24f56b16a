"""Synthetic worlds that write the real on-disk formats (SPEC section 4)."""
