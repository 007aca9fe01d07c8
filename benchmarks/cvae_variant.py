"""Benchmark: one CVAE variant on the HDM05 six-class setting (train bd, bk, dg, mm; hold out tr).

Trains the fast preset with ``key=value`` overrides (values in JSON: ``seed=1``,
``discriminator_conditioning='"projection"'``, ``r1_gamma=1.0``, ``discriminators=false``) into
``--out/NAME`` (resumed if there), samples ``--n`` motions per class (default 300, as ``benchmarks/cvae.py``)
and scores them with the recogniser that ``benchmarks/cvae.py`` trained (``--recogniser``, default
out/bench_cvae_proj/recogniser.pt; trained and saved there if missing). Prints ``name: value`` lines:
recog_acc, fid, fid_heldout, diversity, multimodality, train_minutes. The variants of docs/cvae.md were run this way.
Usage: python benchmarks/cvae_variant.py NAME [key=value ...] [--out DIR] [--recogniser FILE]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("name")
    ap.add_argument("overrides", nargs="*", help="key=value (JSON values) on top of the fast preset")
    ap.add_argument("--data", default=str(ROOT.parent / "shared" / "data" / "hdm05" / "cut"))
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "exp_cvae")
    ap.add_argument("--recogniser", type=Path, default=ROOT / "out" / "bench_cvae_proj" / "recogniser.pt")
    ap.add_argument("--n", type=int, default=300, help="motions per class scored (default 300, as benchmarks/cvae.py)")
    args = ap.parse_args(argv)

    import cvae as B

    from physaug.augment.cvae.sample import load_model
    from physaug.augment.cvae.train import load_config, train
    from physaug.evaluate.recognition import RecogniserConfig, evaluate_generation
    from physaug.io.datasets import leave_one_actor_out, scan

    from physaug.commands import parse_key_values

    ov = parse_key_values(args.overrides, "cvae_variant", bare_words=False)
    data = Path(args.data)
    if not data.is_dir():
        print(f"cvae_variant: no data at {data}", file=sys.stderr)
        return 2
    cfg = load_config("fast", **ov)
    train_c, _ = leave_one_actor_out(scan(data, classes=B.CLASSES), B.HOLDOUT)
    b = load_model(train(train_c, B.CLASSES, cfg, args.out / args.name, progress=False))
    res = evaluate_generation(data, B.CLASSES, B.HOLDOUT, {"gen": B.generated_set(b, args.n)},
                              recogniser=args.recogniser, cfg=RecogniserConfig(epochs=12, length=cfg.length),
                              progress=False)["gen"]
    lines = {"recog_acc": res["accuracy"], "fid": res["fid"], "fid_heldout": res["fid_heldout"],
             "diversity": res["diversity"], "multimodality": res["multimodality"], "train_minutes": b.seconds / 60}
    for k, v in lines.items():
        print(f"{k}: {v:.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
