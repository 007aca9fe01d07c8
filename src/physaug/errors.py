"""The library's own exception types.

Every reader raises :class:`FormatError` for bad input, naming the file, the
line (where there is one) and what is wrong, so that a batch job can log one
clear line per bad file and carry on.
"""
from __future__ import annotations

from pathlib import Path


class PhysaugError(Exception):
    """Base class of every error physaug raises on purpose."""


class ValidationError(PhysaugError, ValueError):
    """A Skeleton, Motion or config failed validation on construction."""


class FormatError(PhysaugError):
    """A file could not be read or written: names the file, line and fault."""

    def __init__(self, path: str | Path | None, message: str, line: int | None = None):
        self.path = str(path) if path is not None else None
        self.line = line
        self.fault = message
        where = self.path or "<input>"
        if line is not None:
            where += f":{line}"
        super().__init__(f"{where}: {message}")
