"""Motion-prediction benchmark: MPJPE per set x predictor, and training speed.

    python benchmarks/prediction.py --quick            # smoke: real + noise, 1 seed, tiny models
    python benchmarks/prediction.py --out out/prediction/tr --sets real,noise,ik=out/prediction/ik_tr

Prints ``name: value`` lines: ``mpjpe_<ms>ms_<set>_<predictor>`` (mean over seeds, mm),
``mpjpe_std_500ms_<set>_<predictor>``, ``change_500ms_<set>_vs_<baseline>_<predictor>_pct``,
``steps_per_s_<predictor>`` (one thread, batch 64) and ``seconds_total``. Finished runs under
``--out`` are reused (resume), so a second call only prints.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from physaug.io.datasets import shared_data_dir  # noqa: E402


def steps_per_second(kind: str, seconds: float = 3.0) -> float:
    import torch

    from physaug.evaluate.prediction.models import make_model

    torch.set_num_threads(1)
    torch.manual_seed(0)
    m = make_model(kind, 84)
    opt = torch.optim.Adam(m.parameters())
    x = torch.randn(64, 42, 84)
    n, t0 = 0, None
    while True:
        loss = (m(x[:, :12]) - x[:, 12:]).pow(2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        n += 1
        if n == 3:
            t0 = time.perf_counter()
        elif n > 3 and time.perf_counter() - t0 > seconds:
            return (n - 3) / (time.perf_counter() - t0)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--data", default=str(shared_data_dir() / "hdm05" / "cut"))
    ap.add_argument("--out", help="output folder (default: a temporary folder)")
    ap.add_argument("--sets", default="real,noise")
    ap.add_argument("--predictors", default="gru,mlp")
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--heldout", default="tr")
    ap.add_argument("--jobs", type=int, default=1)
    a = ap.parse_args()

    from physaug.commands.benchmark_prediction import config_from_args
    from physaug.evaluate.prediction.benchmark import run_benchmark
    from physaug.evaluate.prediction.report import TABLE_FRAMES, frame_ms

    for k in ("gru", "mlp"):
        print(f"steps_per_s_{k}: {steps_per_second(k, 1.0 if a.quick else 3.0):.2f}")
    if not Path(a.data).is_dir():
        print(f"skipped_no_data: {a.data}")
        return 0
    tmp = None
    out = a.out
    if out is None:
        tmp = tempfile.TemporaryDirectory(prefix="physaug_pred_")
        out = tmp.name
    ns = argparse.Namespace(data=a.data, out=out, heldout=a.heldout, sets=a.sets, predictors=a.predictors,
                            seeds=a.seeds, classes=None, steps=None, batch=None, gru_hidden=None, mlp_blocks=None,
                            noise_on=None, real_fraction=None, jobs=a.jobs, threads=None, quick=a.quick, quiet=True)
    cfg = config_from_args(ns)
    res = run_benchmark(cfg, progress=False)
    fold = res["folds"][0] if len(res["folds"]) == 1 else "all"
    for r in res["rows"]:
        if r["fold"] != fold:
            continue
        for k in TABLE_FRAMES:
            print(f"mpjpe_{frame_ms(k):.0f}ms_{r['set']}_{r['predictor']}: {r['mean'][k - 1]:.2f}")
        print(f"mpjpe_std_500ms_{r['set']}_{r['predictor']}: {r['std'][-1]:.2f}")
    for c in res["comparisons"]:
        if c["fold"] == fold:
            print(f"change_500ms_{c['set']}_vs_{c['baseline']}_{c['predictor']}_pct: {c['change_pct']:.2f}")
    print(f"runs: {res['n_runs']}")
    print(f"seconds_total: {res['seconds']:.1f}")
    print(f"train_seconds_summed: {res['train_seconds_total']:.1f}")
    if tmp is not None:
        tmp.cleanup()
    return 0


if __name__ == "__main__":
    sys.exit(main())
