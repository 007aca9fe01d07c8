"""One module per ``physaug`` subcommand (see :mod:`physaug.cli`), and the option grammar they share.

One name per concept, the same in every command: ``--heldout`` (the held-out actor), ``--classes`` (a
comma-separated list, as every list-valued option except lists of files), ``-q/--quiet`` (no progress bars),
``--out``, ``--seed``. Each concept's helper below defines it; old spellings stay accepted and are left out of
``--help`` (:data:`OLD_SPELLINGS`). Options a user sets come first; settings that tune an algorithm go in a
``tuning`` group (:func:`tuning_group`).
"""
from __future__ import annotations

import argparse

#: old spellings, still accepted (each is an alias of the new option), and not shown by ``--help``
OLD_SPELLINGS = {"--holdout": "--heldout", "--no-progress": "--quiet"}


def comma_list(text: str) -> list[str]:
    """``"a,b, c"`` -> ``["a", "b", "c"]`` (the type of every list-valued option)."""
    items = [t.strip() for t in text.split(",") if t.strip()]
    if not items:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a comma-separated list")
    return items


def add_quiet(p, what: str = "progress bars") -> None:
    """``-q/--quiet`` (old spelling ``--no-progress``): ``args.quiet``."""
    p.add_argument("-q", "--quiet", "--no-progress", dest="quiet", action="store_true", help=f"no {what}")


def add_heldout(p, help: str, **kw) -> None:
    """``--heldout`` (old spelling ``--holdout``): ``args.heldout``."""
    p.add_argument("--heldout", "--holdout", dest="heldout", metavar=kw.pop("metavar", "ACTOR"), help=help, **kw)


def add_classes(p, help: str, **kw) -> None:
    """``--classes C1,C2,...``: ``args.classes``, a list (or the default)."""
    p.add_argument("--classes", type=comma_list, metavar="C1,C2,...", help=help, **kw)


def tuning_group(p, what: str = "the algorithm's settings; the defaults are the tested ones"):
    """The help group for settings that tune an algorithm (after the options a user sets)."""
    return p.add_argument_group("tuning", what)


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


def add_batch_arguments(p, *, limits: bool = False) -> None:
    """The options every batch command shares: ``--wait`` (for another run writing to ``--out``), ``-q/--quiet``
    and, with ``limits``, the input checks made before simulating (:class:`physaug.io.batch.InputLimits`), in their
    own help group."""
    p.add_argument("--wait", action="store_true",
                   help="if another physaug run is writing to --out, wait for it to finish (default: stop with "
                        "one line naming its process id)")
    add_quiet(p)
    if limits:
        add_input_limits(p)


def add_input_limits(p) -> None:
    """The input checks made before simulating (:class:`physaug.io.batch.InputLimits`), in their own help group."""
    # defaults: InputLimits's (tests/test_faults.py checks that they agree; numpy stays unloaded here)
    g = p.add_argument_group("input checks", "inputs beyond these are rejected before simulating")
    g.add_argument("--max-root-distance", type=float, default=1000.0, metavar="M",
                   help="reject an input whose root is farther than this from the origin (m)")
    g.add_argument("--max-root-speed", type=float, default=30.0, metavar="M_S",
                   help="reject an input whose root moves faster than this between two frames (m/s)")
    g.add_argument("--max-joint-speed", type=float, default=100.0, metavar="RAD_S",
                   help="reject an input whose root rotation turns faster than this between two frames, or "
                        "another joint on more than --max-fast-fraction of the frames (rad/s)")
    g.add_argument("--max-fast-fraction", type=float, default=0.05, metavar="F",
                   help="fraction of the frames on which joints other than the root may exceed "
                        "--max-joint-speed (isolated flips of real captures)")


def input_limits(args):
    """The :class:`physaug.io.batch.InputLimits` of parsed ``args`` (see :func:`add_batch_arguments`)."""
    from physaug.io.batch import InputLimits

    return InputLimits(max_root_distance_m=args.max_root_distance, max_root_speed_m_s=args.max_root_speed,
                       max_joint_speed_rad_s=args.max_joint_speed,
                       max_fast_fraction=args.max_fast_fraction).validate()
