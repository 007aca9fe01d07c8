"""Atomic file writes: write to a temporary file beside the target, then rename.

A killed job therefore leaves either the old file or the new one, never half
of one."""
from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any, Callable


def _umask() -> int:
    m = os.umask(0)
    os.umask(m)
    return m


def atomic_write(path: str | Path, write: Callable[[Path], None]) -> Path:
    """Call ``write(tmp_path)`` then move ``tmp_path`` onto ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp" + path.suffix, dir=path.parent)
    os.close(fd)
    tmp_p = Path(tmp)
    try:
        write(tmp_p)
        os.chmod(tmp_p, 0o666 & ~_umask())  # mkstemp makes 0600 files; give the usual permissions
        os.replace(tmp_p, path)
    except OSError as e:
        tmp_p.unlink(missing_ok=True)
        raise named(e, path) from None
    except BaseException:
        tmp_p.unlink(missing_ok=True)
        raise
    return path


def named(e: OSError, path: str | Path) -> OSError:
    """``e`` with ``path`` as its file name where it has none (a failed ``write`` names no file)."""
    if e.filename is not None or e.errno is None:
        return e
    return type(e)(e.errno, e.strerror, str(path))


def atomic_write_text(path: str | Path, text: str, encoding: str = "utf-8") -> Path:
    return atomic_write(path, lambda p: p.write_text(text, encoding=encoding))


def atomic_write_json(path: str | Path, obj: Any) -> Path:
    return atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=True, default=str) + "\n")
