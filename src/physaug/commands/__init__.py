"""One module per ``physaug`` subcommand (see :mod:`physaug.cli`)."""
from __future__ import annotations


def parse_key_values(items, context: str, *, bare_words: bool = True) -> dict:
    """``["w_body=100", 'cone="elliptic"']`` -> ``{"w_body": 100, "cone": "elliptic"}``: ``KEY=VALUE`` items with
    JSON values. ``bare_words``: a value that is not JSON is taken as a string (else it is refused: strings
    then need quotes). Errors name ``context`` (e.g. ``"correct --set"``)."""
    import json

    from physaug.errors import ValidationError

    out = {}
    for kv in items or []:
        k, sep, v = kv.partition("=")
        k = k.strip()
        if not sep or not k:
            raise ValidationError(f"{context}: {kv!r} is not KEY=VALUE")
        try:
            out[k] = json.loads(v)
        except json.JSONDecodeError as e:
            if not bare_words:
                raise ValidationError(f"{context}: value of {k!r} is not JSON ({e}); strings need quotes") from None
            out[k] = v
    return out
