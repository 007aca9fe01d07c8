"""``physaug evaluate-generation``: recogniser-based scores of generated motion sets."""
from __future__ import annotations

import argparse

NAME = "evaluate-generation"
HELP = ("train a GRU action recogniser on real clips (held-out actor excluded) and score generated sets: "
        "recognition accuracy, FID, diversity, multimodality")
ORDER = 42


def add_arguments(p: argparse.ArgumentParser) -> None:
    from physaug.commands import add_classes, add_heldout, add_quiet

    p.add_argument("--data", required=True, help="folder of real motion files (e.g. HDM05 cut/)")
    add_classes(p, "action classes to evaluate", required=True)
    add_heldout(p, "held-out actor (not used to train the recogniser), e.g. tr", required=True)
    p.add_argument("--generated", nargs="*", default=[], metavar="NAME=DIR",
                   help="generated sets: folders with a manifest.jsonl (NAME= optional)")
    p.add_argument("--recogniser", help="recogniser file: loaded if it exists, else trained and saved there")
    p.add_argument("--epochs", type=int, help="recogniser training epochs (default 12)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", help="folder for metrics.json")
    add_quiet(p)


def print_metrics(res: dict) -> None:
    print(f"recog_acc_real_train: {res['real_train']['accuracy']:.4f}")
    for name, r in res.items():
        if isinstance(r, dict) and "accuracy" in r:
            print(f"{name}_n: {r['n']}")
            for k in ("accuracy", "fid", "fid_se", "diversity", "multimodality"):
                print(f"{name}_{k}: {r[k]:.4f}")


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from physaug.evaluate.recognition import RecogniserConfig, evaluate_generation, load_set

    sets = {}
    for g in args.generated:
        name, _, d = g.rpartition("=")
        name = name or Path(d).name
        sets[name] = load_set(d, args.classes)
    cfg = RecogniserConfig(seed=args.seed, **({"epochs": args.epochs} if args.epochs else {}))
    res = evaluate_generation(args.data, args.classes, args.heldout, sets, recogniser=args.recogniser, cfg=cfg,
                              out=args.out, seed=args.seed, progress=not args.quiet)
    print_metrics(res)
    return 0
