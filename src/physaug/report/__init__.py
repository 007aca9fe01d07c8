"""The HTML report of a pipeline run: ``out/report/index.html``.

Tables (per class: sources, generated, corrected, kept; plausibility before and
after correction), plots (reward distributions, metric changes), animated
comparisons (original green, generated blue, physics-corrected red) and, when
``out/prediction`` holds a motion-prediction benchmark, its table and plot.
Everything is static files beside ``index.html``; open it in any browser.
"""
from __future__ import annotations

import html
import json
import logging
from pathlib import Path
from typing import Any, Sequence

import numpy as np

log = logging.getLogger("physaug.report")

_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;margin:2em auto;max-width:1100px;color:#222}
h1{font-size:1.6em} h2{font-size:1.25em;margin-top:1.6em;border-bottom:1px solid #ddd}
table{border-collapse:collapse;margin:.6em 0} td,th{border:1px solid #ccc;padding:.25em .6em;text-align:right}
th{background:#f3f3f3} td:first-child,th:first-child{text-align:left}
.small{color:#666;font-size:.9em} img{max-width:100%;border:1px solid #eee}
.g{color:#2ca02c;font-weight:bold}.b{color:#1f77b4;font-weight:bold}.r{color:#d62728;font-weight:bold}
code{background:#f6f6f6;padding:0 .2em}
"""


def _table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    def cell(v: Any) -> str:
        if isinstance(v, float):
            return f"{v:.3g}" if abs(v) < 1e4 else f"{v:.0f}"
        return html.escape(str(v))

    h = "".join(f"<th>{html.escape(str(c))}</th>" for c in header)
    body = "".join("<tr>" + "".join(f"<td>{cell(v)}</td>" for v in r) + "</tr>" for r in rows)
    return f"<table><tr>{h}</tr>{body}</table>"


def _mean(rows: list[dict], key: str, sub: str) -> float:
    vals = [float(r[key][sub]) for r in rows if isinstance(r.get(key), dict) and r[key].get(sub) is not None]
    return float(np.mean(vals)) if vals else float("nan")


def _assist(rows: list[dict]) -> list[str]:
    """The corrections' root assist: mean of the per-clip means and the largest per-clip max, of |F| / (m g) and of
    |tau| / (m g h) (0 for the sampling corrector, which applies none)."""
    if not rows:
        return ["-", "-"]
    out = []
    for q in ("force_bw", "torque_bwh"):
        mean = float(np.mean([float(r.get(f"residual_{q}_mean") or 0.0) for r in rows]))
        mx = max(float(r.get(f"residual_{q}_max") or 0.0) for r in rows)
        out.append(f"{mean:.3f} ({mx:.3f})")
    return out


def _plots(out: Path, corrected: list[dict], threshold: float) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    imgs = []
    if corrected:
        fig, ax = plt.subplots(figsize=(6, 3.2), dpi=100)
        for method, color in (("ik", "#1f77b4"), ("cvae", "#9467bd")):
            v = [float(r.get("reward_mean", np.nan)) for r in corrected if r.get("method") == method]
            v = [x for x in v if np.isfinite(x)]
            if v:
                ax.hist(v, bins=np.linspace(0, 1, 21), alpha=0.6, color=color, label=f"{method} (n={len(v)})")
        ax.axvline(threshold, color="k", ls="--", lw=1, label=f"keep threshold {threshold:g}")
        ax.set_xlabel("mean per-step reward of the correction")
        ax.set_ylabel("motions")
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(out / "reward_hist.png")
        plt.close(fig)
        imgs.append("reward_hist.png")
    return imgs


def _examples(ctx: Any, out: Path, kept: list[dict], n: int, fps: float) -> list[tuple[str, str]]:
    from physaug.io import load_motion
    from physaug.viz import save_animation

    shown = []
    by_method: dict[str, list[dict]] = {}
    for r in kept:
        by_method.setdefault(str(r.get("method")), []).append(r)
    picks: list[dict] = []
    while len(picks) < n and any(by_method.values()):
        for m in list(by_method):
            if by_method[m] and len(picks) < n:
                picks.append(by_method[m].pop(0))
    for k, r in enumerate(picks):
        cid = r["output"]
        stage = str(r.get("method"))
        gen = Path(str(r.get("generated")))
        cor = next((ctx.out / "corrected" / stage).rglob(Path(cid).name), ctx.out / "corrected" / stage / Path(cid).name)
        motions, colors, labels = [], [], []
        try:
            src = r.get("source")
            if stage == "ik" and src and Path(src).exists():
                motions.append(load_motion(src))
                colors.append("original")
                labels.append("original")
            for path, col, lab in ((gen, "generated", stage), (cor, "corrected", "physics-corrected")):
                asf = path.with_suffix(".asf")
                motions.append(load_motion(path, skeleton=asf if asf.exists() and path.suffix == ".amc" else None))
                colors.append(col)
                labels.append(lab)
            name = f"example_{k}.gif"
            save_animation(motions, out / name, colors=colors, labels=labels, fps=fps, size=(560, 420),
                           title=f"{r.get('label')}: {Path(cid).name}", progress=False)
            shown.append((name, f"{r.get('label')} / {stage}: reward {float(r.get('reward_mean') or 0):.2f}"))
        except Exception as e:  # a picture must never break the report
            log.warning("report: example %s not drawn: %s", cid, e)
    return shown


def _markdown_html(md: str) -> str:
    """The benchmark's markdown (headings, pipe tables, bullet lists, paragraphs) as HTML; images
    are left out (the report embeds the plot itself)."""
    out: list[str] = []
    table: list[list[str]] = []
    items: list[str] = []

    def flush() -> None:
        if table:
            head, body = table[0], [r for r in table[1:] if not all(set(c) <= set("-: ") for c in r)]
            out.append("<table><tr>" + "".join(f"<th>{html.escape(c)}</th>" for c in head) + "</tr>"
                       + "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>" for r in body)
                       + "</table>")
            table.clear()
        if items:
            out.append("<ul>" + "".join(f"<li>{html.escape(x)}</li>" for x in items) + "</ul>")
            items.clear()

    for line in md.splitlines():
        t = line.strip()
        if t.startswith("|"):
            if items:
                flush()
            table.append([c.strip() for c in t.strip("|").split("|")])
            continue
        if t.startswith("- "):
            if table:
                flush()
            items.append(t[2:])
            continue
        flush()
        if not t or t.startswith("!["):
            continue
        if t.startswith("#"):
            level = min(6, len(t) - len(t.lstrip("#")) + 2)  # '# x' -> h3 under the report's h2
            out.append(f"<h{level}>{html.escape(t.lstrip('#').strip())}</h{level}>")
        else:
            out.append(f"<p>{html.escape(t)}</p>")
    flush()
    return "\n".join(out)


def _prediction_section(ctx: Any, out: Path) -> str:
    """The motion-prediction table and plot, when ``out/prediction`` holds a benchmark run
    (``physaug benchmark-prediction --out OUT/prediction``)."""
    import shutil

    from physaug.evaluate.prediction.report import report_section

    pred = ctx.out / "prediction"
    if not (pred / "prediction.md").exists():
        return ""
    sec = report_section(pred)
    parts = ["<h2>Motion prediction</h2>", _markdown_html(sec["markdown"])]
    if Path(sec["plot"]).exists():
        shutil.copyfile(sec["plot"], out / "prediction.png")
        parts.append('<img src="prediction.png" alt="MPJPE against horizon">')
    return "\n".join(parts)


def write_report(ctx: Any) -> Path:
    """Write ``ctx.out/report/index.html`` from the run's manifests; returns its path."""
    from physaug.io.atomic import atomic_write_text
    from physaug.io.manifest import read_manifest

    out = ctx.out / "report"
    out.mkdir(parents=True, exist_ok=True)
    ik = [r for r in read_manifest(ctx.out / "ik" / "manifest.jsonl") if "error" not in r]
    cv = read_manifest(ctx.out / "cvae" / "manifest.jsonl")
    ds = read_manifest(ctx.out / "dataset" / "manifest.jsonl")
    # one row per corrected motion, with its class and stage (from the dataset manifest, which sees them all)
    cor = [dict(r, method=r.get("method")) for r in ds if not any(str(w).startswith("rejected") for w in
                                                                   (r.get("rejected_because") or []))]
    classes = list(ctx.classes)
    rows = []
    for c in classes + ["all"]:
        def f(rs, c=c):
            return [r for r in rs if c == "all" or r.get("label") == c]
        n_src = sum(1 for s in ctx.sources if c == "all" or s.label == c)
        cc = f(cor)
        kept = [r for r in f(ds) if r.get("kept")]
        rows.append([c, n_src, len(f(ik)), len(f(cv)), len(cc), sum(bool(r.get("success")) for r in cc),
                     float(np.mean([r.get("reward_mean", np.nan) for r in cc])) if cc else float("nan"), len(kept),
                     f"{100.0 * len(kept) / max(1, len(cc)):.0f}%", *_assist(cc)])
    counts = _table(["class", "sources", "IK", "CVAE", "corrected", "success", "reward mean", "kept", "kept %",
                     "assist |F|/mg mean (max)", "assist |τ|/mgh mean (max)"], rows)
    metric_rows = []
    for method in ("ik", "cvae"):
        rs = [r for r in cor if r.get("method") == method]
        if not rs:
            continue
        for key, name in (("penetration_mm", "penetration (mm)"), ("penetration_max_mm", "penetration max (mm)"),
                          ("floating_mm", "floating (mm)"), ("skate_mm_per_frame", "skating (mm/frame)"),
                          ("skate_ratio", "skating ratio"), ("jerk", "jerk (m/s^3)")):
            b, a = _mean(rs, "metrics_before", key), _mean(rs, "metrics_after", key)
            if np.isfinite(b) or np.isfinite(a):
                # a reduction is only meaningful against a clearly non-zero input
                meaningful = np.isfinite(a) and np.isfinite(b) and b > (0.5 if key.endswith("mm") else 1e-3)
                red = f"{100 * (a / b - 1):+.0f}%" if meaningful else "n/a (input ~0)"
                tol = max(0.05 * abs(b), 0.02 if key == "skate_ratio" else 0.2) if np.isfinite(b) else np.nan
                verdict = ("-" if not (np.isfinite(a) and np.isfinite(b)) else "same" if abs(a - b) <= tol
                           else "better" if a < b else "worse")
                metric_rows.append([method, name, b, a, red, "lower", verdict])
    metrics = _table(["input", "metric", "before", "after", "change", "better is", "verdict"], metric_rows) \
        if metric_rows else "<p class=small>no corrections yet</p>"
    reasons = ctx.stats.get("dataset", {}).get("reasons", {})
    reason_html = _table(["rejected because", "motions"], sorted(reasons.items())) if reasons else ""
    imgs = _plots(out, cor, ctx.cfg.filter.min_reward)
    kept_rows = [r for r in ds if r.get("kept")]
    # show kept motions; with none kept, show corrected ones anyway (the report says which)
    ex = _examples(ctx, out, kept_rows or cor, ctx.cfg.report.examples, ctx.cfg.report.fps)
    from physaug.viz.sim import report_figures  # the simulated humanoid of one clip (physaug render-sim)
    ex += report_figures(ctx.out, kept_rows or cor, out)
    run_info = ctx.out / "run.json"
    versions = json.loads(run_info.read_text()).get("versions", {}) if run_info.exists() else {}
    parts = [
        "<!doctype html><html><head><meta charset='utf-8'><title>physaug report</title>",
        f"<style>{_CSS}</style></head><body>",
        "<h1>physaug: augmented dataset report</h1>",
        f"<p class=small>output folder <code>{html.escape(str(ctx.out))}</code>; seed {ctx.cfg.seed}; "
        f"held-out actor <code>{html.escape(ctx.cfg.data.heldout or '-')}</code>; corrector "
        f"<code>{html.escape(ctx.cfg.correct.method)}</code>; versions: "
        + html.escape(", ".join(f"{k} {v}" for k, v in versions.items() if v and k != "platform")) + "</p>",
        "<h2>Motions per stage</h2>", counts,
        "<p class=small>kept = corrected without a fall or drift (success), mean reward &ge; "
        f"{ctx.cfg.filter.min_reward}" + (", and recognised as its class" if ctx.cfg.filter.recogniser else "")
        + ". assist = the non-physical root wrench the corrector applied (a policy trained with a root assist; 0 for "
        "the sampling corrector): the mean over the clips of each clip's mean, and the largest per-clip max, of "
        "|F| / (m g) and |τ| / (m g h), h the humanoid's standing pelvis height.</p>", reason_html,
        "<h2>Physical plausibility before and after correction</h2>",
        "<p class=small>Each figure of the generated motions (before) and of their physics-corrected versions (after), "
        "at the source's frame rate, each motion on its own floor (the reference judge's definitions). Lower is "
        "better for every figure: a verdict \"worse\" means the correction made that figure worse, \"same\" is "
        "within 5 %.</p>", metrics,
        "".join(f'<img src="{i}" alt="{i}">' for i in imgs),
        "<h2>Examples</h2><p><span class=g>original</span> &middot; <span class=b>generated</span> &middot; "
        "<span class=r>physics-corrected</span></p>",
        "".join(f'<figure><img src="{n}" alt="{html.escape(c)}"><figcaption class=small>{html.escape(c)}'
                "</figcaption></figure>" for n, c in ex) or "<p class=small>no kept motions to show</p>",
        _prediction_section(ctx, out),
        "</body></html>",
    ]
    path = out / "index.html"
    atomic_write_text(path, "\n".join(parts))
    log.info("report: %s", path)
    return path
