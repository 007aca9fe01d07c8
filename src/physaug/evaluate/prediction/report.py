"""Tables and plots of the prediction benchmark (and the entry points a report can call).

``aggregate(runs)`` -> results dict; ``write_report(results, out)`` writes
``prediction.md``, ``prediction.csv``, ``prediction.json`` and ``prediction.png``;
``load_results(out)`` / ``report_section(out)`` read them back for an HTML report.
"""
from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from physaug.evaluate.prediction.data import FPS, N_PRED

#: table columns: predicted frame (1-based, 60 Hz) -> milliseconds
TABLE_FRAMES = (5, 10, 20, 24, 30)


def frame_ms(k: int) -> float:
    return 1000.0 * k / FPS


def _stats(curves: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean and sample std (ddof=1; 0 with one seed) over seeds of ``[S, 30]`` curves."""
    m = curves.mean(0)
    s = curves.std(0, ddof=1) if curves.shape[0] > 1 else np.zeros_like(m)
    return m, s


def aggregate(runs: Sequence[dict], cfg: Any = None) -> dict[str, Any]:
    """Mean ± std over seeds per (fold, set, predictor), and over folds (``fold="all"``: each
    seed's curve averaged over the folds first) when there are several folds; plus the
    seed-paired change at the last horizon of every set against ``real`` and ``noise``."""
    set_order = list(cfg.sets) if cfg is not None else []
    pred_order = list(cfg.predictors) if cfg is not None else []
    for r in runs:
        if r["set"] not in set_order:
            set_order.append(r["set"])
        if r["predictor"] not in pred_order:
            pred_order.append(r["predictor"])
    if "zero" in pred_order:
        pred_order = [p for p in pred_order if p != "zero"] + ["zero"]
    folds = sorted({r["heldout"] for r in runs})
    by: dict[tuple, dict[int, np.ndarray]] = {}
    for r in runs:
        by.setdefault((r["heldout"], r["set"], r["predictor"]), {})[int(r["seed"])] = np.asarray(r["mpjpe_mm"])
    if len(folds) > 1:
        for s in set_order:
            for p in pred_order:
                per = [by.get((f, s, p), {}) for f in folds]
                seeds = set.intersection(*(set(d) for d in per)) if all(per) else set()
                if seeds:
                    by[("all", s, p)] = {sd: np.mean([d[sd] for d in per], 0) for sd in sorted(seeds)}
    rows = []
    for f in folds + (["all"] if len(folds) > 1 else []):
        for p in pred_order:
            for s in set_order:
                d = by.get((f, s, p))
                if not d:
                    continue
                seeds = sorted(d)
                m, sd = _stats(np.stack([d[k] for k in seeds]))
                rows.append({"fold": f, "set": s, "predictor": p, "seeds": seeds, "mean": m.tolist(), "std": sd.tolist(),
                             "per_seed": {str(k): d[k].tolist() for k in seeds}})
    comps = []
    for f in folds + (["all"] if len(folds) > 1 else []):
        for p in pred_order:
            if p == "zero":
                continue
            for base in ("real", "noise"):
                b = by.get((f, base, p))
                if not b:
                    continue
                for s in set_order:
                    if s == base or (base == "noise" and s == "real"):
                        continue
                    d = by.get((f, s, p))
                    if not d:
                        continue
                    seeds = sorted(set(b) & set(d))
                    if not seeds:
                        continue
                    last_b = np.array([b[k][-1] for k in seeds])
                    last_s = np.array([d[k][-1] for k in seeds])
                    rel = 100.0 * (last_s - last_b) / last_b
                    comps.append({"fold": f, "predictor": p, "set": s, "baseline": base, "horizon_ms": frame_ms(N_PRED),
                                  "set_mm": float(last_s.mean()), "baseline_mm": float(last_b.mean()),
                                  "change_pct": float(100.0 * (last_s.mean() - last_b.mean()) / last_b.mean()),
                                  "change_pct_per_seed": rel.tolist(), "better_all_seeds": bool(np.all(last_s < last_b))})
    return {"horizons_ms": [frame_ms(k) for k in range(1, N_PRED + 1)], "table_frames": list(TABLE_FRAMES),
            "folds": folds, "sets": set_order, "predictors": pred_order, "rows": rows, "comparisons": comps,
            "n_runs": len(runs)}


SET_LABELS = {"real": "real only", "noise": "real + noise (1% std)", "ik": "real + IK", "cvae": "real + CVAE",
              "ikcvae": "real + IK + CVAE", "physics": "real + IK + CVAE, physics-corrected",
              "kept_uncorrected": "real + the same kept motions, uncorrected"}
PRED_LABELS = {"gru": "residual GRU", "mlp": "siMLPe MLP", "zero": "zero velocity"}


def markdown_table(results: dict[str, Any], fold: str | None = None) -> str:
    """One markdown table: rows set x predictor, columns MPJPE (mm, mean ± std over seeds)
    at the table horizons, the mean over all 30 horizons, and the change at 500 ms vs real."""
    fold = fold or (results["folds"][0] if len(results["folds"]) == 1 else "all")
    cols = results["table_frames"]
    head = (["predictor", "training set", "seeds"] + [f"{frame_ms(k):.0f} ms" for k in cols]
            + ["mean 1-30", f"Δ{frame_ms(N_PRED):.0f} ms vs real"])
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    comp = {(c["predictor"], c["set"]): c for c in results["comparisons"]
            if c["fold"] == fold and c["baseline"] == "real"}
    for r in results["rows"]:
        if r["fold"] != fold:
            continue
        m, s = np.asarray(r["mean"]), np.asarray(r["std"])
        per = np.stack([np.asarray(v) for v in r["per_seed"].values()]).mean(1)
        ms = f"{per.mean():.1f} ± {per.std(ddof=1) if len(per) > 1 else 0.0:.1f}"
        c = comp.get((r["predictor"], r["set"]))
        delta = f"{c['change_pct']:+.1f}%" if c else ("—" if r["set"] == "real" else "")
        cells = ([PRED_LABELS.get(r["predictor"], r["predictor"]), SET_LABELS.get(r["set"], r["set"]),
                  str(len(r["seeds"])) if r["predictor"] != "zero" else "–"]
                 + [f"{m[k - 1]:.1f} ± {s[k - 1]:.1f}" for k in cols] + [ms, delta])
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def csv_text(results: dict[str, Any]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["fold", "set", "predictor", "frame", "ms", "mpjpe_mean_mm", "mpjpe_std_mm", "n_seeds"])
    for r in results["rows"]:
        for k in range(N_PRED):
            w.writerow([r["fold"], r["set"], r["predictor"], k + 1, f"{frame_ms(k + 1):.1f}", f"{r['mean'][k]:.3f}",
                        f"{r['std'][k]:.3f}", len(r["seeds"])])
    return buf.getvalue()


def plot(results: dict[str, Any], path: str | Path, fold: str | None = None) -> Path:
    """MPJPE vs horizon, one panel per learned predictor, one line (± std band) per training set."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from physaug.io.atomic import atomic_write

    fold = fold or (results["folds"][0] if len(results["folds"]) == 1 else "all")
    preds = [p for p in results["predictors"] if p != "zero"] or ["zero"]
    t = np.asarray(results["horizons_ms"])
    fig, axes = plt.subplots(1, len(preds), figsize=(5.5 * len(preds), 4.2), squeeze=False, sharey=True)
    zero = next((r for r in results["rows"] if r["fold"] == fold and r["predictor"] == "zero"), None)
    for ax, p in zip(axes[0], preds):
        for r in results["rows"]:
            if r["fold"] != fold or r["predictor"] != p:
                continue
            m, s = np.asarray(r["mean"]), np.asarray(r["std"])
            ln, = ax.plot(t, m, label=SET_LABELS.get(r["set"], r["set"]), lw=1.6)
            ax.fill_between(t, m - s, m + s, color=ln.get_color(), alpha=0.2, lw=0)
        if zero is not None:
            ax.plot(t, zero["mean"], "--", color="0.5", lw=1, label="zero velocity")
        ax.set_title(f"{PRED_LABELS.get(p, p)} (held out: {fold})")
        ax.set_xlabel("prediction horizon (ms)")
        ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel("MPJPE (mm)")
    axes[0, -1].legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    path = Path(path)
    atomic_write(path, lambda q: fig.savefig(q, dpi=110, format=path.suffix.lstrip(".") or "png"))
    plt.close(fig)
    return path


def verdict_lines(results: dict[str, Any], fold: str | None = None) -> list[str]:
    """Plain statements: each augmented set against real-only and noise at the longest horizon."""
    fold = fold or (results["folds"][0] if len(results["folds"]) == 1 else "all")
    out = []
    for c in results["comparisons"]:
        if c["fold"] != fold:
            continue
        per = ", ".join(f"{v:+.1f}%" for v in c["change_pct_per_seed"])
        out.append(f"- {PRED_LABELS.get(c['predictor'], c['predictor'])}, {SET_LABELS.get(c['set'], c['set'])} vs "
                   f"{SET_LABELS.get(c['baseline'], c['baseline'])} at {c['horizon_ms']:.0f} ms: "
                   f"{c['set_mm']:.1f} vs {c['baseline_mm']:.1f} mm ({c['change_pct']:+.1f}%; per seed {per}; "
                   f"{'lower on every seed' if c['better_all_seeds'] else 'not lower on every seed'})")
    # the aim: physics-corrected augmentation >= 10% below real-only at the longest horizon, and below noise
    for p in results["predictors"]:
        vs = {c["baseline"]: c for c in results["comparisons"]
              if c["fold"] == fold and c["predictor"] == p and c["set"] == "physics"}
        if "real" in vs:
            ok_real = vs["real"]["change_pct"] <= -10.0
            ok_noise = "noise" in vs and vs["noise"]["change_pct"] < 0
            out.append(f"- aim ({PRED_LABELS.get(p, p)}): physics-corrected set {vs['real']['change_pct']:+.1f}% vs "
                       f"real-only (needs <= -10%), "
                       + (f"{vs['noise']['change_pct']:+.1f}% vs noise" if "noise" in vs else "no noise set")
                       + f": {'MET' if ok_real and ok_noise else 'NOT MET'}")
    return out


def write_report(results: dict[str, Any], out: str | Path) -> dict[str, Path]:
    from physaug.io.atomic import atomic_write_json, atomic_write_text

    out = Path(out)
    folds = results["folds"] + (["all"] if len(results["folds"]) > 1 else [])
    parts = ["# Motion-prediction benchmark\n",
             "MPJPE (mm) over 28 joints, mean ± std over seeds, held-out actor(s): "
             f"{', '.join(results['folds'])}. 12 observed -> 30 predicted frames at 60 Hz. "
             "See docs/prediction.md for the protocol.\n"]
    for f in folds:
        parts += [f"\n## Held out: {f}\n\n", markdown_table(results, f), "\n", "\n".join(verdict_lines(results, f)),
                  "\n"]
    if results.get("seconds") is not None:
        parts.append(f"\nWall time {results['seconds']:.0f} s (training {results.get('train_seconds_total', 0):.0f} s "
                     f"summed over runs), {results['n_runs']} runs.\n")
    parts.append("\n![MPJPE vs horizon](prediction.png)\n")
    paths = {"md": atomic_write_text(out / "prediction.md", "".join(parts)),
             "csv": atomic_write_text(out / "prediction.csv", csv_text(results)),
             "json": atomic_write_json(out / "prediction.json", results)}
    paths["png"] = plot(results, out / "prediction.png", folds[-1])
    return paths


def load_results(out: str | Path) -> dict[str, Any]:
    """The results a benchmark run wrote to ``out/prediction.json``."""
    return json.loads((Path(out) / "prediction.json").read_text())


def report_section(out: str | Path) -> dict[str, Any]:
    """What an HTML report needs: ``{"markdown", "plot" (path), "results"}``."""
    out = Path(out)
    return {"markdown": (out / "prediction.md").read_text(), "plot": out / "prediction.png",
            "results": load_results(out)}
