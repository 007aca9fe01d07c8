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


def add_batch_arguments(p, *, limits: bool = False) -> None:
    """The options every batch command shares: ``--wait`` (for another run writing to ``--out``) and, with
    ``limits``, the input checks made before simulating (:class:`physaug.io.batch.InputLimits`)."""
    p.add_argument("--wait", action="store_true",
                   help="if another physaug run is writing to --out, wait for it to finish (default: stop with "
                        "one line naming its process id)")
    if limits:  # defaults: InputLimits's (tests/test_faults.py checks that they agree; numpy stays unloaded here)
        p.add_argument("--max-root-distance", type=float, default=1000.0, metavar="M",
                       help="reject an input whose root is farther than this from the origin (m)")
        p.add_argument("--max-root-speed", type=float, default=30.0, metavar="M_S",
                       help="reject an input whose root moves faster than this between two frames (m/s)")
        p.add_argument("--max-joint-speed", type=float, default=100.0, metavar="RAD_S",
                       help="reject an input whose root rotation turns faster than this between two frames, or "
                            "another joint on more than --max-fast-fraction of the frames (rad/s)")
        p.add_argument("--max-fast-fraction", type=float, default=0.05, metavar="F",
                       help="fraction of the frames on which joints other than the root may exceed "
                            "--max-joint-speed (isolated flips of real captures)")


def input_limits(args):
    """The :class:`physaug.io.batch.InputLimits` of parsed ``args`` (see :func:`add_batch_arguments`)."""
    from physaug.io.batch import InputLimits

    return InputLimits(max_root_distance_m=args.max_root_distance, max_root_speed_m_s=args.max_root_speed,
                       max_joint_speed_rad_s=args.max_joint_speed,
                       max_fast_fraction=args.max_fast_fraction).validate()
