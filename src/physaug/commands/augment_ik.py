"""``physaug augment-ik --spec SPEC FILES... --n N --seed S --out DIR``: IK augmentation.

Writes ``N`` new motions per source, named ``<source path>_ik<k>.<ext>`` (the path
relative to the sources' common folder) in the source's format (or ``--format``),
a manifest row per motion (``DIR/manifest.jsonl``: source, spec, p_key, keyframe,
seed, clamped, errors; a source that cannot be read: a rejected row saying why)
and the resolved spec + versions (``DIR/run.json``). A rerun skips motions the
manifest lists for the same source content, ASF and settings whose file exists.
One run per folder at a time. Exit status: 0 all written, 1 none, 3 some. See
docs/ik.md.
"""
from __future__ import annotations

import argparse

from physaug.commands import add_batch_arguments

NAME = "augment-ik"
HELP = "IK augmentation: new motions whose effector reaches a target drawn from the class's region"
ORDER = 40


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("files", nargs="+", metavar="FILE", help="source motions (.amc, .bvh, .npz)")
    p.add_argument("--spec", required=True, help="class spec (TOML), e.g. configs/ik/hdm05_kickLFront1Reps.toml")
    p.add_argument("--n", type=int, default=4, help="new motions per source")
    p.add_argument("--seed", type=int, default=0, help="random seed (motion k of a source is seeded by "
                                                       "seed, the source's name and k)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--format", choices=["same", "amc", "bvh", "npz"], default="same",
                   help="output format ('same': the source's)")
    p.add_argument("--keep-dofs", action="store_true",
                   help="project the result onto the source skeleton's dofs (a hinge knee stays a hinge; "
                        "lossy: the manifest's key_error_written_mm says by how much). Default: the chain's "
                        "joints get three dofs in the written skeleton, so files keep the IK result exactly")
    p.add_argument("--skeleton", help="ASF file for AMC sources (default: found beside each AMC)")
    p.add_argument("--no-verify", action="store_true", help="do not read each written file back to measure "
                                                             "its keyframe error")
    add_batch_arguments(p)
    p.add_argument("--map", metavar="M.toml", help="joint map onto the humanoid (physaug map FILE --map M.toml shows it)")


def run(args: argparse.Namespace) -> int:
    import logging
    from pathlib import Path

    import numpy as np

    from physaug.augment.ik import load_spec
    from physaug.errors import ValidationError
    from physaug.io import load_motion
    from physaug.batch import ik_jobs
    from physaug.io.batch import open_batch, output_names, run_jobs
    from physaug.io.manifest import write_run_info

    from physaug.io.jointmap import use_joint_map

    use_joint_map(args.map)
    log = logging.getLogger("physaug.augment_ik")
    if args.n < 1:
        raise ValidationError(f"--n must be at least 1, got {args.n}")
    spec = load_spec(args.spec)
    out = Path(args.out)
    base = output_names(args.files, "same" if args.format == "same" else "." + args.format)

    def name(src, k):
        b = Path(base[str(src)])
        return b.with_name(f"{b.stem}_ik{k:03d}{b.suffix}").as_posix()

    worst, clamped = [0.0], [0]

    def check(item, path, mo, ctx):  # the keyframe error of the file as written, read back
        r, eff = ctx
        row = {"spec_path": spec.path, "format": path.suffix[1:], "keep_dofs": bool(args.keep_dofs),
               "frames": mo.n_frames}
        clamped[0] += int(r.clamped)
        if args.no_verify:
            worst[0] = max(worst[0], r.key_error_m)
            return row
        back = load_motion(path) if path.suffix != ".amc" else load_motion(path, skeleton=path.with_suffix(".asf"))
        e = float(np.linalg.norm(back.positions()[r.keyframe, eff] - r.p_key))
        worst[0] = max(worst[0], e)
        return {**row, "key_error_written_mm": round(e * 1e3, 6)}

    jobs = ik_jobs([(f, args.n) for f in dict.fromkeys(map(str, args.files))], lambda src: spec, name,
                   seed=args.seed, options={"format": args.format, "keep_dofs": bool(args.keep_dofs)},
                   skeleton=args.skeleton, keep_dofs=args.keep_dofs)
    with open_batch(out, wait=args.wait) as batch:
        write_run_info(out, {"command": NAME, "spec": spec.to_dict(), "files": list(args.files), "n": args.n,
                             "seed": args.seed, "format": args.format, "keep_dofs": args.keep_dofs,
                             "skeleton": args.skeleton})
        tally, written = run_jobs(batch, jobs, progress=not args.quiet, desc="augment-ik", check=check, log=log)
    print(f"augment-ik: {written} written, {tally.skipped} already done, {tally.rejected + tally.failed} failed "
          f"-> {out}/ (keyframe error max {worst[0] * 1e3:.4f} mm, {clamped[0]} targets clamped to reach)")
    print(tally.line("augment-ik", out))
    return tally.exit_code()
