"""``physaug augment-ik --spec SPEC FILES... --n N --seed S --out DIR``: IK augmentation.

Writes ``N`` new motions per source, named ``<source stem>_ik<k>.<ext>`` in the
source's format (or ``--format``), a manifest row per motion
(``DIR/manifest.jsonl``: source, spec, p_key, keyframe, seed, clamped, errors)
and the resolved spec + versions (``DIR/run.json``). A rerun skips motions the
manifest already lists whose file exists. See docs/ik.md.
"""
from __future__ import annotations

import argparse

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
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--map", metavar="M.toml", help="joint map onto the humanoid (physaug map FILE --map M.toml shows it)")


def _stream(stem: str) -> int:
    import zlib

    return zlib.crc32(stem.encode("utf-8"))


def run(args: argparse.Namespace) -> int:
    import logging
    from pathlib import Path

    import numpy as np
    from tqdm import tqdm

    from physaug.augment.ik import augment, load_spec, project_to_dofs
    from physaug.errors import PhysaugError, ValidationError
    from physaug.io import load_motion, save_motion
    from physaug.io.manifest import Manifest, write_run_info

    from physaug.io.jointmap import use_joint_map

    use_joint_map(args.map)
    log = logging.getLogger("physaug.augment_ik")
    if args.n < 1:
        raise ValidationError(f"--n must be at least 1, got {args.n}")
    spec = load_spec(args.spec)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    write_run_info(out, {"command": NAME, "spec": spec.to_dict(), "files": list(args.files), "n": args.n,
                         "seed": args.seed, "format": args.format, "keep_dofs": args.keep_dofs,
                         "skeleton": args.skeleton})
    man = Manifest(out / "manifest.jsonl", key="output")
    written = skipped = failed = 0
    worst = 0.0
    clamped = 0
    bar = tqdm(total=len(args.files) * args.n, desc="augment-ik", unit="motion", disable=args.no_progress)
    for f in args.files:
        src = Path(f)
        suffix = src.suffix.lower() if args.format == "same" else "." + args.format
        names = {k: f"{src.stem}_ik{k:03d}{suffix}" for k in range(args.n)}
        todo = [k for k, nm in names.items() if not (nm in man and (out / nm).exists())]
        skipped += args.n - len(todo)
        bar.update(args.n - len(todo))
        if not todo:
            continue
        try:
            m = load_motion(src, skeleton=args.skeleton)
            results = augment(m, spec, seed=args.seed, stream=_stream(src.stem), indices=todo)
        except PhysaugError as e:
            log.error("%s", e)
            failed += len(todo)
            bar.update(len(todo))
            continue
        eff = m.skeleton.index(spec.resolve(m.skeleton).effector)
        for r in results:
            mo = project_to_dofs(r.motion, m.skeleton) if args.keep_dofs else r.motion
            path = out / names[r.index]
            save_motion(mo, path)
            row = {"output": path.name, "source": str(src), "spec": spec.name, "spec_path": spec.path,
                   "seed": args.seed, "stream": _stream(src.stem), "format": suffix[1:],
                   "keep_dofs": bool(args.keep_dofs), "frames": mo.n_frames, **r.row()}
            if not args.no_verify:
                back = load_motion(path) if suffix != ".amc" else load_motion(path, skeleton=path.with_suffix(".asf"))
                e = float(np.linalg.norm(back.positions()[r.keyframe, eff] - r.p_key))
                row["key_error_written_mm"] = round(e * 1e3, 6)
                worst = max(worst, e)
            else:
                worst = max(worst, r.key_error_m)
            clamped += int(r.clamped)
            man.append(row)
            written += 1
            bar.update(1)
    bar.close()
    print(f"augment-ik: {written} written, {skipped} already done, {failed} failed -> {out}/ "
          f"(keyframe error max {worst * 1e3:.4f} mm, {clamped} targets clamped to reach)")
    return 1 if failed else 0
