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


def _alternatives(f) -> list[str]:
    return [a.strip().split("[")[0] for a in str(f.type).split("|")]


def _from_text(f, text: str):
    """A value written as text (``--set KEY=VALUE``): JSON (``2``, ``true``, ``[1, 2]``, ``{"a": 1}``), except that
    a string field keeps the text as it is and a list field also takes ``a,b,c``."""
    import json

    alts = _alternatives(f)
    if "str" in alts:
        return text
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        if "list" in alts:
            return [v.strip() for v in text.split(",") if v.strip()]
        return text  # refused below as the wrong type, naming the key


def parse_fields(cls, d: dict, where: str, *, text: bool = False) -> dict:
    """The strict config loader: ``d`` checked against the dataclass ``cls``'s fields, or one ValidationError
    naming ``where`` and the key. Unknown keys are refused (the known ones listed), and so is a value of the wrong
    type (:func:`check_field_types`: ``2.7`` is not an int, ``0.5`` not a bool); an int for a float field is
    returned as a float. ``text``: string values are command-line text, read as :func:`_from_text` says."""
    fields = {f.name: f for f in dataclasses.fields(cls)}
    out = {}
    for k, v in d.items():
        f = fields.get(k)
        if f is None:
            raise ValidationError(f"{where}: unknown key {k!r} (known: {', '.join(fields)})")
        if text and isinstance(v, str):
            v = _from_text(f, v)
        check_field_types(cls, {k: v}, where)
        if _alternatives(f) == ["float"] and not isinstance(v, float):
            v = float(v)
        out[k] = v
    return out
