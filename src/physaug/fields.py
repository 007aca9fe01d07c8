"""Type checks of configuration values against a dataclass's field annotations.

Configs come from TOML files, JSON ``--set`` values and dicts saved with outputs; a value of the wrong type
(``ctrl_ramp = "false"``, which Python would take as true, or ``samples = "abc"``) must be refused with the key's
name before it reaches the code, not fail somewhere inside it.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from physaug.errors import ValidationError


def _is_number(v) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))


_CHECKS = {
    "None": lambda v: v is None,
    "bool": lambda v: isinstance(v, (bool, np.bool_)),
    "int": lambda v: isinstance(v, (int, np.integer)) and not isinstance(v, bool),
    "float": _is_number,
    "str": lambda v: isinstance(v, str),
    # a tuple field holds numbers (layer sizes, speeds, frame offsets, control steps)
    "tuple": lambda v: isinstance(v, (list, tuple, np.ndarray)) and all(_is_number(x) for x in v),
    "list": lambda v: isinstance(v, (list, tuple, np.ndarray)),
    "dict": lambda v: isinstance(v, dict),
}


def check_field_types(cls, d: dict, where: str) -> None:
    """Refuse, naming ``where`` and the key, a value of ``d`` whose type is none of its field's annotation
    (``float | None``: a number or None; ints stand in for floats, bools for nothing). Annotations this does not
    know (arrays, classes) and unknown keys are left to the caller."""
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for k, v in d.items():
        f = fields.get(k)
        if f is None:
            continue
        alts = [a.strip().split("[")[0] for a in str(f.type).split("|")]
        if any(a not in _CHECKS for a in alts):
            continue
        if not any(_CHECKS[a](v) for a in alts):
            want = " or ".join("a list of numbers" if a == "tuple" else a for a in alts)
            raise ValidationError(f"{where}: {k} must be {want}, got {v!r} ({type(v).__name__})")
