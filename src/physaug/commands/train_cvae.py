"""``physaug train-cvae --data DIR --classes ... --out DIR``: train the CVAE augmenter."""
from __future__ import annotations

import argparse

NAME = "train-cvae"
HELP = "train the class-conditioned LSTM CVAE (with sequence and frame discriminators) on mocap clips"
ORDER = 40


def add_arguments(p: argparse.ArgumentParser) -> None:
    from physaug.commands import add_classes, add_heldout, add_quiet, comma_list, tuning_group

    p.add_argument("--data", required=True, help="folder of motion files (e.g. HDM05 cut/)")
    add_classes(p, "action classes to learn", required=True)
    p.add_argument("--out", required=True, help="output folder (checkpoint.pt, model.pt, config.json, log.jsonl)")
    add_heldout(p, "actors to leave out of training, comma-separated, e.g. tr", type=comma_list, default=[],
                metavar="A1,A2,...", action="extend")
    p.add_argument("--config", default="fast", help="preset name (paper, fast, tiny) or a TOML file")
    p.add_argument("--seed", type=int, help="override the preset's seed")
    p.add_argument("--no-resume", action="store_true", help="start over even if out/checkpoint.pt exists")
    add_quiet(p)
    t = tuning_group(p, "override the preset's settings")
    t.add_argument("--epochs", type=int, help="override the preset's epochs")
    t.add_argument("--no-discriminators", action="store_true", help="ablation: L = L_recon + L_prior only")
    t.add_argument("--threads", type=int, help="torch threads (default: the preset's)")


def run(args: argparse.Namespace) -> int:
    import logging

    from physaug.augment.cvae.train import load_config, train
    from physaug.errors import ValidationError
    from physaug.io.datasets import scan

    log = logging.getLogger("physaug.train-cvae")
    cfg = load_config(args.config, epochs=args.epochs, seed=args.seed, threads=args.threads,
                      discriminators=False if args.no_discriminators else None)
    clips = scan(args.data, classes=args.classes)
    clips = [c for c in clips if c.actor not in set(args.heldout)]
    missing = sorted(set(args.classes) - {c.label for c in clips})
    if missing:
        raise ValidationError(f"--classes: no clips of {missing} under {args.data}")
    log.info("%d clips, %d classes, actors %s; preset %s, %d epochs", len(clips), len(args.classes),
             sorted({c.actor for c in clips if c.actor}), cfg.preset, cfg.epochs)
    path = train(clips, args.classes, cfg, args.out, resume=not args.no_resume, progress=not args.quiet)
    print(f"model: {path}")
    return 0
