"""The one error type of the GROUNDED data layer (thesis 6.4; ARCHITECTURE.md "Errors and safety").

Every malformed input (truncated or non-numeric frame file, missing sensor directory,
non-monotonic timestamps, NaN poses, values not allowed by Table 6.2, ...) raises
``GroundedFormatError``. It is a ``ValueError`` so callers that only know the standard library
can still catch it, and it carries the file, the line and/or field, and the expected form.
"""

from __future__ import annotations

from src.utils.errors import MapliteError



class GroundedFormatError(MapliteError, ValueError):
    """A GROUNDED file does not have the documented form.

    Attributes:
        file: the offending file or directory (str), or None.
        line: 1-based line number in ``file``, or None.
        field: column / field name (or 'column N'), or None.
        problem: what was found.
        expected: the documented form, or None.
    """

    def __init__(self, file, problem: str, *, expected: str | None = None,
                 line: int | None = None, field: str | None = None):
        self.file = str(file) if file is not None else None
        self.line = line
        self.field = field
        self.problem = problem
        self.expected = expected
        where = self.file or "<input>"
        if line is not None:
            where += f":{line}"
        if field is not None:
            where += f" field '{field}'"
        message = f"{where}: {problem}"
        if expected:
            message += f"; expected {expected}"
        super().__init__(message)

    def __reduce__(self):
        # Keep the keyword-only attributes across pickling (worker processes re-raise these).
        return (_rebuild, (self.file, self.problem, self.expected, self.line, self.field))


def _rebuild(file, problem, expected, line, field):
    return GroundedFormatError(file, problem, expected=expected, line=line, field=field)
