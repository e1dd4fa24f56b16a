"""Readers for real ground-penetrating-radar recordings (GSSI DZT), used to check the synthetic
LGPR world (thesis 5.4) against real radar data."""

from src.data.gpr.dzt import DztFormatError, DztHeader, DztLine, parse_header, read_dzt

__all__ = ["DztFormatError", "DztHeader", "DztLine", "parse_header", "read_dzt"]
