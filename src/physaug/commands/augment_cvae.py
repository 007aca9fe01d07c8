"""``physaug augment-cvae --model CKPT --class C --n N --seed S --out DIR``: sample new motions."""
from __future__ import annotations

import argparse

from physaug.commands import add_batch_arguments

NAME = "augment-cvae"
HELP = "generate N motions of a class with a trained CVAE; writes files and manifest.jsonl rows (exit 0: all written)"
ORDER = 41

def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--model", required=True, help="model.pt (or checkpoint.pt) from train-cvae")
    p.add_argument("--class", dest="label", required=True, help="action class to generate")
    p.add_argument("--n", type=int, default=10, help="number of motions")
    p.add_argument("--seed", type=int, default=0, help="sampling seed (same seed, same motions)")
    p.add_argument("--out", required=True, help="output folder (files under OUT/CLASS/, rows in OUT/manifest.jsonl)")
    p.add_argument("--format", choices=["amc", "bvh", "npz"], help="file format (default: the training data's)")
    p.add_argument("--skeleton", help="decode onto this skeleton file (ASF/BVH/npz) instead of the model's reference")
    p.add_argument("--fps", type=float, help="output frame rate (default: the training data's, e.g. 120)")
    add_batch_arguments(p)


def run(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    import torch

    from physaug.augment.cvae.sample import load_model
    from physaug.augment.cvae.train import versions
    from physaug.batch import cvae_job
    from physaug.errors import ValidationError
    from physaug.io.atomic import atomic_write_json
    from physaug.io.batch import open_batch, run_jobs

    if args.n < 1:
        raise ValidationError(f"--n must be >= 1, got {args.n}")
    b = load_model(args.model)
    ck = torch.load(args.model, weights_only=False, map_location="cpu")
    fmt = args.format or ck.get("source_format") or "amc"
    fps = args.fps or ck.get("source_fps") or b.spec.fps
    sk = None
    if args.skeleton:
        suf = Path(args.skeleton).suffix.lower()
        if suf == ".asf":
            from physaug.io import load_asf

            sk = load_asf(args.skeleton)
        else:
            from physaug.io import load_motion

            sk = load_motion(args.skeleton).skeleton
    out = Path(args.out)
    names = [(Path(args.label) / f"cvae_{args.label}_s{args.seed}_{i:04d}.{fmt}").as_posix() for i in range(args.n)]
    model = str(Path(args.model).resolve())
    job = cvae_job(b, args.label, names, seed=args.seed, model_path=args.model, fps=fps, skeleton=sk,
                   skeleton_path=args.skeleton, options={"format": fmt},
                   row={"model": model, "model_epoch": b.epoch})

    def check(item, path, m, ctx):
        return {"path": item.name, "skeleton": m.skeleton.name, "fps": m.fps}

    with open_batch(out, wait=args.wait) as batch:
        tally, written = run_jobs(batch, [job], progress=not args.quiet, desc="augment-cvae", check=check)
        atomic_write_json(out / f"augment_cvae_{args.label}_s{args.seed}.json",
                          {"args": {k: v for k, v in vars(args).items() if not k.startswith("_")},
                           "model_epoch": b.epoch, "model_config": b.config, "format": fmt, "fps": fps,
                           "versions": versions()})
    print(json.dumps({"written": written, "skipped": tally.skipped, "out": str(out),
                      "manifest": str(out / "manifest.jsonl")}))
    print(tally.line("augment-cvae", out))
    return tally.exit_code()
