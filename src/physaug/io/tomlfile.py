"""Reading TOML configs and specs with one clear error naming the file."""
from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from physaug.errors import ValidationError


def read_toml(path: str | Path, what: str = "config") -> dict[str, Any]:
    """The table of a TOML file; :class:`ValidationError` naming ``what`` and the file if it is
    missing, unreadable or not valid TOML."""
    p = Path(path)
    try:
        return tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ValidationError(f"{what} {p}: not found") from None
    except (OSError, UnicodeDecodeError) as e:
        raise ValidationError(f"{what} {p}: cannot be read: {e}") from None
    except tomllib.TOMLDecodeError as e:
        raise ValidationError(f"{what} {p}: not valid TOML: {e}") from None
