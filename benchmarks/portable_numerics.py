"""Benchmark: what the portable CPU numerics (``physaug.PORTABLE_NUMERICS``) buy and cost.

MKL and oneDNN pick their kernels by the host's instruction set, so without the portable settings the same seed
trains different weights on an AVX2 and an AVX-512 host. This trains the fast CVAE preset for a few epochs
(``--epochs``, the discriminators joining half way) in fresh processes, each under one numerics mode:

* ``native``: the libraries' own choice of kernels (physaug's default);
* ``portable``: ``PHYSAUG_PORTABLE_NUMERICS=1``;
* ``avx2_host``: an AVX2 host, emulated by holding MKL, oneDNN and ATen to AVX2 kernels (the oracle).

Prints ``name: value`` lines: ``cpu_capability`` (ATen's view of this host), ``weights_<mode>_equal_avx2_host``,
``seconds_per_epoch_<mode>_plain`` / ``_adversarial`` (medians over ``--repeats``, the modes run in turn) and
``portable_over_native_time`` (the adversarial epochs'). Data: the HDM05 six-class training actors in ../shared if
present, else the bundled sample (few clips: timings then mean little).
Usage: python benchmarks/portable_numerics.py [--epochs 4] [--repeats 2] [--data DIR]
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
CLASSES = ["kickLFront1Reps", "jogLeftCircle4StepsRstart", "sneak2StepsLStart", "grabHighR", "depositFloorR",
           "throwBasketball"]
MODES = {
    "native": {},
    "portable": {"PHYSAUG_PORTABLE_NUMERICS": "1"},
    "avx2_host": {"MKL_ENABLE_INSTRUCTIONS": "AVX2", "ONEDNN_MAX_CPU_ISA": "AVX2", "ATEN_CPU_CAPABILITY": "avx2"},
}
CHILD = """
import hashlib, json, sys
import torch
from physaug.augment.cvae.train import load_config, train
from physaug.io.datasets import leave_one_actor_out, scan
data, out, epochs, classes = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4].split(",")
clips = scan(data, classes=classes)
if any(c.actor == "tr" for c in clips) and len({c.actor for c in clips}) > 1:
    clips, _ = leave_one_actor_out(clips, "tr")
classes = sorted({c.label for c in clips}, key=classes.index)
cfg = load_config("fast", epochs=epochs, adv_start_epoch=epochs // 2)
p = train(clips, classes, cfg, out, progress=False, resume=False)
b = torch.load(p, weights_only=False)
rows = [json.loads(r) for r in open(out + "/log.jsonl")]
t = [rows[0]["seconds"]] + [rows[i]["seconds"] - rows[i - 1]["seconds"] for i in range(1, len(rows))]
print(json.dumps({"hash": hashlib.sha1(b"".join(v.numpy().tobytes() for v in b["cvae"].values())).hexdigest(),
                  "plain": t[1:epochs // 2], "adversarial": t[epochs // 2 + 1:], "clips": len(clips)}))
"""


def run(mode: str, data: Path, out: Path, epochs: int) -> dict:
    from physaug import NUMERICS_ENV

    drop = {*NUMERICS_ENV, *MODES["avx2_host"]}
    env = {k: v for k, v in os.environ.items() if k not in drop}
    env.update(MODES[mode], PYTHONPATH=str(ROOT / "src") + os.pathsep + env.get("PYTHONPATH", ""))
    r = subprocess.run([sys.executable, "-c", CHILD, str(data), str(out), str(epochs), ",".join(CLASSES)],
                       env=env, capture_output=True, text=True)
    if r.returncode != 0:
        raise SystemExit(f"portable_numerics: the {mode} run failed:\n{r.stderr[-3000:]}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--epochs", type=int, default=4, help="even, >= 4: the first epoch of each half is not timed")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--data", type=Path, default=None)
    args = ap.parse_args(argv)
    if args.epochs < 4 or args.epochs % 2:
        ap.error("--epochs must be even and at least 4")
    from physaug.io.datasets import shared_data_dir

    data = args.data or shared_data_dir() / "hdm05" / "cut"
    if not data.is_dir():
        data = ROOT / "data" / "sample" / "hdm05"
    import torch

    res: dict[str, list[dict]] = {m: [] for m in MODES}
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.repeats):
            for m in MODES:
                res[m].append(run(m, data, Path(tmp) / f"{m}{k}", args.epochs))
    oracle = res["avx2_host"][0]["hash"]
    lines: dict[str, object] = {"cpu_capability": torch.backends.cpu.get_cpu_capability(),
                                "data": str(data), "clips": res["native"][0]["clips"], "epochs": args.epochs}
    for m, rs in res.items():
        if len({r["hash"] for r in rs}) != 1:
            lines[f"weights_{m}_repeatable"] = False
        lines[f"weights_{m}_equal_avx2_host"] = rs[0]["hash"] == oracle
    for m, rs in res.items():
        for part in ("plain", "adversarial"):
            lines[f"seconds_per_epoch_{m}_{part}"] = statistics.median(x for r in rs for x in r[part])
    lines["portable_over_native_time"] = (lines["seconds_per_epoch_portable_adversarial"]
                                          / lines["seconds_per_epoch_native_adversarial"])
    for k, v in lines.items():
        print(f"{k}: {v:.4f}" if isinstance(v, float) else f"{k}: {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
