"""Copy a trained PPO policy into the shipped models (``models/<name>.pt``, package data ``physaug/models``) with its
training record beside it: ``<name>_run.json`` (the run's resolved config, motion source and versions, and its
summary) and ``<name>_progress.csv`` (the training log, one row per iteration).

Paths in the record are made portable: the run folder reads ``RUN``, the shared data keeps its path relative to
the repository (``../shared/data/...``), and a scratch path under ``out/`` is replaced by ``--describe TEXT`` (what
the file was, e.g. the CVAE of a benchmark's fold), so the repository names no machine path.

Prints ``name: value`` lines: the files written and their sizes, the policy's assist (mode and scale), its
iteration and env steps.
Usage: python benchmarks/ship_policy.py RUN --name hdm05_kick [--policy policy.pt] [--describe TEXT]
"""
from __future__ import annotations

import argparse
import json
import re
import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))


def portable(obj, run: Path, describe: str):
    """``obj`` (JSON-like) with the run folder as ``RUN``, shared-data paths from ``../shared/data/`` on and paths
    under ``out/`` as ``describe``."""
    if isinstance(obj, dict):
        return {k: portable(v, run, describe) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [portable(v, run, describe) for v in obj]
    if not isinstance(obj, str):
        return obj
    s = obj.replace(str(run.resolve()), "RUN").replace(str(run), "RUN")
    s = re.sub(r"^.*?/shared/data/", "../shared/data/", s)
    if re.match(r"^(\./)?out/", s) or re.search(r"(^|/)out/", s) and not s.startswith("../shared"):
        s = describe
    if s.startswith("/"):
        raise SystemExit(f"ship_policy: an absolute path is left in the record: {s!r}")
    return s


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run", type=Path, help="a train-policy output folder")
    ap.add_argument("--name", required=True, help="shipped name (models/<name>.pt)")
    ap.add_argument("--policy", default="policy.pt", help="the run's policy file to ship (default policy.pt)")
    ap.add_argument("--describe", default="a scratch file of the run (not shipped)",
                    help="what stands in for paths under out/")
    args = ap.parse_args()
    import torch

    from physaug.physics.ppo.correct import load_policy

    from physaug.errors import PhysaugError
    from physaug.io.atomic import atomic_write

    src = args.run / args.policy
    try:
        load_policy(src)  # a policy file, or one clear error
    except PhysaugError as e:
        ap.error(str(e))
    obj = torch.load(src, map_location="cpu", weights_only=False)
    obj["meta"] = portable(obj.get("meta", {}), args.run, args.describe)
    models = ROOT / "models"
    out = models / f"{args.name}.pt"
    record = {"policy": args.policy, "run": portable(json.loads((args.run / "run.json").read_text()), args.run,
                                                   args.describe)}
    if (args.run / "summary.json").exists():
        record["summary"] = json.loads((args.run / "summary.json").read_text())
    # each file written whole or not at all: a failed copy leaves the shipped files as they were
    atomic_write(out, lambda p: torch.save(obj, p))
    atomic_write(models / f"{args.name}_run.json", lambda p: Path(p).write_text(json.dumps(record, indent=1) + "\n"))
    atomic_write(models / f"{args.name}_progress.csv", lambda p: shutil.copyfile(args.run / "progress.csv", p))
    b = load_policy(out)
    for f in (out, models / f"{args.name}_run.json", models / f"{args.name}_progress.csv"):
        print(f"{f.name}_bytes: {f.stat().st_size}")
    print(f"assist: {b.env.residual} at scale {b.env.assist_scale:g}")
    print(f"iteration: {b.meta.get('iteration')}")
    print(f"env_steps: {b.meta.get('env_steps')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
