"""The root of the project's error classes (ARCHITECTURE.md "Errors and safety").

Every error the project raises on purpose for bad input or an unusable model derives from
``MapliteError``: ``GroundedFormatError``, ``LidarFormatError``, ``MapFormatError``,
``ModelMetadataError``, ``ConfigError`` and the others. A caller (or the fault suite in
``tests/faults/``) tells "the input was refused with a message naming the file and field" apart
from a bug by this one class. Each subclass is also a ``ValueError`` (or ``RuntimeError``) so that
code which only knows the standard library can still catch it.
"""

from __future__ import annotations


class MapliteError(Exception):
    """An input, file or model that the project refused, with a message saying where and what was expected."""
