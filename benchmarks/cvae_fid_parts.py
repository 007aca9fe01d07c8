"""Diagnosis of the CVAE benchmark's FID: its mean and covariance parts, and per-class mean shifts.

For each trained model folder given (``model.pt`` inside; e.g. out/bench_cvae_proj/full and
out/bench_cvae_proj/no_discriminators), samples ``--n`` motions per class (default 50; ``benchmarks/cvae.py``
scores 300, so pass ``--n 300`` to match it) with the benchmark's sampling seeds, embeds them with the
benchmark's recogniser (``--recogniser``) and prints, against the real training-actor clips:
``fid`` = ``mean_part`` (|mu_g - mu_r|^2) + ``cov_part`` (the trace term), the mean within-class feature
scatter (trace of each class's covariance) and the mean over classes of |mu_g(c) - mu_r(c)|^2
(``class_mean_shift``).

With ``--versus DIR ...`` (as many folders as the first list, in the same order: e.g. the same training seeds of
another variant) it also scores those and prints, per quantity, the paired difference first list minus second:
``paired_<quantity>_mean``, ``paired_<quantity>_se`` (standard error over the pairs) and ``paired_<quantity>_lower``
(pairs where the first is lower).
With ``--sample-offsets 0 1 2 ...`` each model is sampled that many times (offset 0: the benchmark's sampling
seeds, offset ``o``: seeds ``k + 1000 o``); its figures are the means over the draws, and ``fid_sampling_sd`` (the
FID's standard deviation between draws of one model, pooled) and ``fid_between_model_sd`` (of the models' mean FIDs)
say how much of the spread is the sampling. ``--n`` sets the motions per class and draw. Each draw's figures are
kept in ``fid_parts_cache.json`` in the model's folder (keyed by the recogniser's hash, data, n and offset), so a
rerun scores only what is new. ``--bootstrap`` adds each model's bootstrap FID standard error
(``recognition.fid_sampling_se``), to check it against ``fid_sampling_sd``.
Usage: python benchmarks/cvae_fid_parts.py DIR [DIR ...] [--versus DIR [DIR ...]] [--n N] [--sample-offsets O ...]
"""
from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))


QUANTITIES = ("fid", "mean_part", "cov_part", "within_class_scatter", "class_mean_shift")


def read_cache(path: Path) -> dict:
    """The scored draws kept beside a model; an unreadable cache is reported and scored again, not trusted."""
    if not path.is_file():
        return {}
    try:
        cache = json.loads(path.read_text())
        if isinstance(cache, dict):
            return cache
        problem = "not a JSON object"
    except (OSError, ValueError) as e:
        problem = str(e)
    print(f"cvae_fid_parts: {path}: unreadable cache ({problem}); its draws are scored again", file=sys.stderr)
    return {}


def fid_parts(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """``(mean part, covariance part)`` of the Frechet distance between feature sets ``a`` and ``b``."""
    from scipy import linalg

    s1, s2 = np.cov(a, rowvar=False), np.cov(b, rowvar=False)
    root = linalg.sqrtm(s1 @ s2).real
    return float(np.sum((a.mean(0) - b.mean(0)) ** 2)), float(np.trace(s1) + np.trace(s2) - 2 * np.trace(root))


def class_stats(f: np.ndarray, labels, classes) -> tuple[float, dict]:
    lab = np.asarray(labels)
    within = float(np.mean([np.trace(np.cov(f[lab == c], rowvar=False)) for c in classes]))
    return within, {c: f[lab == c].mean(0) for c in classes}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("models", nargs="+", type=Path)
    ap.add_argument("--data", default=str(ROOT.parent / "shared" / "data" / "hdm05" / "cut"))
    ap.add_argument("--recogniser", type=Path, default=ROOT / "out" / "bench_cvae_proj" / "recogniser.pt")
    ap.add_argument("--n", type=int, default=50)
    ap.add_argument("--sample-offsets", type=int, nargs="+", default=[0],
                    help="draws of each model (0: the benchmark's sampling seeds); with several, each model's "
                         "figures are the mean over the draws, and the sampling noise is printed")
    ap.add_argument("--bootstrap", action="store_true",
                    help="also print each model's bootstrap FID standard error (recognition.fid_sampling_se), the "
                         "mean over its draws: to set beside fid_sampling_sd")
    ap.add_argument("--versus", nargs="+", type=Path, default=[],
                    help="as many model folders as the first list: print paired differences (first minus these)")
    args = ap.parse_args(argv)
    if args.versus and len(args.versus) != len(args.models):
        print(f"cvae_fid_parts: --versus needs as many folders as the first list ({len(args.models)}), "
              f"got {len(args.versus)}", file=sys.stderr)
        return 2
    for d in [*args.models, *args.versus]:
        if not (d / "model.pt").is_file():
            print(f"cvae_fid_parts: no model.pt in {d}", file=sys.stderr)
            return 2

    import cvae as B

    from physaug.augment.cvae.sample import load_model
    from physaug.evaluate.recognition import Recogniser, fid_sampling_se
    from physaug.io.atomic import atomic_write_json
    from physaug.io import load_motion
    from physaug.io.datasets import leave_one_actor_out, scan

    if not args.recogniser.is_file():
        print(f"cvae_fid_parts: no recogniser at {args.recogniser} (run benchmarks/cvae.py first)", file=sys.stderr)
        return 2
    rec = Recogniser.load(args.recogniser)
    rec_id = hashlib.sha256(args.recogniser.read_bytes()).hexdigest()[:16]
    train_c, _ = leave_one_actor_out(scan(Path(args.data), classes=B.CLASSES), B.HOLDOUT)
    _, f_real = rec.predict([load_motion(c.path) for c in train_c])
    w_real, mu_real = class_stats(f_real, [c.label for c in train_c], B.CLASSES)
    print(f"real_within_class_scatter: {w_real:.2f}")
    scores, draws = {}, {}
    for d in dict.fromkeys([*args.models, *args.versus]):  # a folder in both lists is scored once
        bundle = None
        name = str(d).replace("/", "_")
        per_draw = []
        cache_path = d / "fid_parts_cache.json"
        cache = read_cache(cache_path)
        for off in args.sample_offsets:
            key = f"recogniser={rec_id}|data={args.data}|n={args.n}|offset={off}"
            if key not in cache or (args.bootstrap and "fid_bootstrap_se" not in cache[key]):
                bundle = bundle or load_model(d / "model.pt")
                ms, ls = B.generated_set(bundle, args.n, off)
                _, f = rec.predict(ms)
                mp, cp = fid_parts(f, f_real)
                w, mu = class_stats(f, ls, B.CLASSES)
                shift = float(np.mean([np.sum((mu[c] - mu_real[c]) ** 2) for c in B.CLASSES]))
                cache[key] = {"fid": mp + cp, "mean_part": mp, "cov_part": cp, "within_class_scatter": w,
                              "class_mean_shift": shift}
                if args.bootstrap:
                    cache[key]["fid_bootstrap_se"] = fid_sampling_se(f, f_real, ls)
                atomic_write_json(cache_path, cache)  # a killed run keeps the draws already scored
            per_draw.append(cache[key])
            if len(args.sample_offsets) > 1:
                print(f"{name}_draw{off}_fid: {cache[key]['fid']:.2f}", flush=True)
        scores[d] = {k: float(np.mean([p[k] for p in per_draw])) for k in QUANTITIES}
        if args.bootstrap:
            print(f"{name}_fid_bootstrap_se: {np.mean([p['fid_bootstrap_se'] for p in per_draw]):.2f}", flush=True)
        draws[d] = per_draw
        for k, v in scores[d].items():
            print(f"{name}_{k}: {v:.2f}", flush=True)
    if len(args.sample_offsets) > 1:
        # one-way decomposition of the per-draw FIDs: within a model (the sampling) and between models
        fids = np.array([[p["fid"] for p in per_draw] for per_draw in draws.values()])  # [models, draws]
        within = float(np.sqrt(fids.var(axis=1, ddof=1).mean()))
        print(f"fid_sampling_sd: {within:.4f}")
        if args.bootstrap:  # the bootstrap's estimate of the same, pooled the same way (root mean square)
            boot = np.array([[p["fid_bootstrap_se"] for p in per_draw] for per_draw in draws.values()])
            print(f"fid_bootstrap_se_pooled: {float(np.sqrt((boot ** 2).mean())):.4f}")
        if len(fids) > 1:
            print(f"fid_between_model_sd: {float(fids.mean(axis=1).std(ddof=1)):.4f}")
    if args.versus:
        for k in scores[args.models[0]]:
            diff = np.array([scores[a][k] - scores[b][k] for a, b in zip(args.models, args.versus)])
            se = float(diff.std(ddof=1) / np.sqrt(len(diff))) if len(diff) > 1 else float("nan")
            print(f"paired_{k}_mean: {diff.mean():.4f}")
            print(f"paired_{k}_se: {se:.4f}")
            print(f"paired_{k}_lower: {int(np.sum(diff < 0))}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
