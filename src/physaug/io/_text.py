"""Helpers shared by the text-format readers."""
from __future__ import annotations

from pathlib import Path

from physaug.errors import FormatError


def read_text(path: str | Path) -> str:
    """File contents decoded as Latin-1 (HDM05 headers are Latin-1).

    Raises FormatError for a missing, empty or binary file."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except FileNotFoundError:
        raise FormatError(p, "file not found") from None
    except OSError as e:
        raise FormatError(p, f"cannot read: {e.strerror or e}") from None
    if not data.strip():
        raise FormatError(p, "empty file")
    head = data[:4096]
    bad = sum(1 for b in head if b < 32 and b not in (9, 10, 13, 12))
    if b"\x00" in head or bad > len(head) * 0.01:
        raise FormatError(p, "binary data where a text file was expected")
    return data.decode("latin-1")


def to_float(tok: str, path: str | Path, line: int, what: str) -> float:
    try:
        v = float(tok)
    except ValueError:
        raise FormatError(path, f"{what}: expected a number, got {tok!r}", line) from None
    if v != v or v in (float("inf"), float("-inf")):
        raise FormatError(path, f"{what}: non-finite value {tok!r}", line)
    return v
