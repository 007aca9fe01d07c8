"""``physaug augment-cvae --model CKPT --class C --n N --seed S --out DIR``: sample new motions."""
from __future__ import annotations

import argparse

NAME = "augment-cvae"
HELP = "generate N motions of a class with a trained CVAE; writes files and manifest.jsonl rows"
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


def run(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    import torch

    from physaug.augment.cvae.sample import generate, load_model
    from physaug.augment.cvae.train import versions
    from physaug.errors import ValidationError
    from physaug.io import save_motion
    from physaug.io.atomic import atomic_write_json
    from physaug.io.manifest import Manifest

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
    motions = generate(b, args.label, args.n, args.seed, skeleton=sk, fps=fps)
    out = Path(args.out)
    man = Manifest(out / "manifest.jsonl", key="id")
    written = 0
    for i, m in enumerate(motions):
        rel = (Path(args.label) / f"cvae_{args.label}_s{args.seed}_{i:04d}.{fmt}").as_posix()
        if rel in man and (out / rel).is_file():
            continue  # done by an earlier (perhaps interrupted) run with the same seed
        save_motion(m, out / rel)
        man.append({"id": rel, "path": rel, "label": args.label, "method": "cvae", "seed": args.seed, "index": i,
                    "model": str(Path(args.model).resolve()), "model_epoch": b.epoch, "skeleton": m.skeleton.name,
                    "frames": m.n_frames, "fps": m.fps})
        written += 1
    atomic_write_json(out / f"augment_cvae_{args.label}_s{args.seed}.json",
                      {"args": {k: v for k, v in vars(args).items() if not k.startswith("_")},
                       "model_epoch": b.epoch, "model_config": b.config, "format": fmt, "fps": fps,
                       "versions": versions()})
    print(json.dumps({"written": written, "skipped": len(motions) - written, "out": str(out),
                      "manifest": str(out / "manifest.jsonl")}))
    return 0
