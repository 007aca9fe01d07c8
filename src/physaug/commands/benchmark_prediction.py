"""``physaug benchmark-prediction``: does augmentation make motion prediction better?

MotionAug's protocol on HDM05: leave one actor out, six classes, 12 observed -> 30
predicted frames at 60 Hz, MPJPE (mm) per horizon, mean ± std over seeds, for each
training set (real only, real + noise, real + augmented folders) and predictor."""
from __future__ import annotations

import argparse

NAME = "benchmark-prediction"
HELP = "motion-prediction benchmark (GRU / siMLPe) on real vs augmented training sets; writes table and plot"
DESCRIPTION = __doc__
ORDER = 70


def add_arguments(p: argparse.ArgumentParser) -> None:
    from physaug.commands import add_classes, add_heldout, add_quiet, tuning_group

    p.add_argument("--data", required=True, help="folder of real clips (e.g. shared/data/hdm05/cut)")
    p.add_argument("--out", required=True, help="output folder (prediction.md/.csv/.json/.png, config.json, runs/)")
    add_heldout(p, default="tr", metavar="A1,A2,...|all",
                help="held-out actor(s), comma-separated, or 'all' for every leave-one-actor-out fold")
    p.add_argument("--sets", default="real,noise",
                   help="training sets: real, noise, NAME=DIR[+DIR...] (augmented folders with a manifest.tsv; "
                        "'{heldout}' in DIR is the fold's actor), e.g. real,noise,ik=A,cvae=B,ikcvae=A+B,physics=C")
    p.add_argument("--predictors", default="gru,mlp", help="comma-separated: gru, mlp (zero velocity is always added)")
    p.add_argument("--seeds", default="0,1,2", help="comma-separated seeds")
    add_classes(p, "classes, comma-separated (default: the six MotionAug classes)")
    p.add_argument("--quick", action="store_true", help="tiny smoke run: 1 seed, small models, 60 steps")
    add_quiet(p)
    t = tuning_group(p, "training settings of the predictors")
    t.add_argument("--steps", type=int, help="max optimiser steps per run (default 1500; --quick 60)")
    t.add_argument("--batch", type=int, help="batch size (default 64)")
    t.add_argument("--gru-hidden", type=int, help="GRU units (default 256; Martinez used 1024)")
    t.add_argument("--mlp-blocks", type=int, help="siMLPe MLP blocks (default 8)")
    t.add_argument("--noise-on", choices=["inputs", "sequence"], help="noise set: perturb observed frames only "
                   "(default) or the whole window")
    t.add_argument("--real-fraction", type=float,
                   help="share of each batch drawn from real windows in augmented sets (default: uniform over the union)")
    t.add_argument("--jobs", type=int, default=1, help="parallel runs (each with one torch thread)")
    t.add_argument("--threads", type=int, help="torch threads per run when --jobs 1 (default 1)")


def config_from_args(args: argparse.Namespace):
    from dataclasses import replace

    from physaug.errors import ValidationError
    from physaug.evaluate.prediction.benchmark import BenchmarkConfig, parse_sets
    from physaug.evaluate.prediction.data import SIX_CLASSES
    from physaug.evaluate.prediction.train import TrainConfig

    def ints(s: str, what: str) -> list[int]:
        try:
            return [int(x) for x in s.split(",") if x.strip()]
        except ValueError:
            raise ValidationError(f"{what}: expected comma-separated integers, got {s!r}") from None

    tc = TrainConfig.quick() if args.quick else TrainConfig(threads=1)
    over = {k: v for k, v in {"steps": args.steps, "batch": args.batch, "gru_hidden": args.gru_hidden,
                              "mlp_blocks": args.mlp_blocks, "noise_on": args.noise_on,
                              "real_fraction": args.real_fraction, "threads": args.threads}.items() if v is not None}
    if over.get("steps", 1) < 1 or over.get("batch", 1) < 1:
        raise ValidationError("--steps and --batch must be >= 1")
    rf = over.get("real_fraction")
    if rf is not None and not 0.0 <= rf <= 1.0:
        raise ValidationError(f"--real-fraction must be in [0, 1], got {rf}")
    tc = replace(tc, **over)
    seeds = ints(args.seeds, "--seeds")
    if args.quick and args.seeds == "0,1,2":
        seeds = [0]
    classes = list(args.classes or SIX_CLASSES)
    if args.heldout == "all":
        from physaug.io.datasets import scan

        held = sorted({c.actor for c in scan(args.data, classes=classes) if c.actor})
    else:
        held = [h.strip() for h in args.heldout.split(",") if h.strip()]
    if args.jobs < 1:
        raise ValidationError(f"--jobs must be >= 1, got {args.jobs}")
    return BenchmarkConfig(data=args.data, out=args.out, heldout=held, classes=classes, sets=parse_sets(args.sets),
                           predictors=[p for p in args.predictors.split(",") if p and p != "zero"], seeds=seeds,
                           train=tc, jobs=args.jobs, quick=bool(args.quick))


def run(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    from physaug.evaluate.prediction.benchmark import run_benchmark
    from physaug.evaluate.prediction.report import verdict_lines

    cfg = config_from_args(args)
    res = run_benchmark(cfg, progress=not args.quiet)
    out = Path(cfg.out)
    print((out / "prediction.md").read_text().split("\n![")[0].strip())
    if not res["comparisons"]:
        return 0
    print(json.dumps({"out": str(out), "runs": res["n_runs"], "seconds": res["seconds"],
                      "verdict": len(verdict_lines(res))}))
    return 0
