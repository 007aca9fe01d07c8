"""The run report of ``physaug correct``: ``report.md`` plus per-clip error-curve PNGs in ``DIR/curves/``.

Each clip's row reports its root assist (the residual root wrench of a policy trained with one, 0 for the sampling
corrector): mean and max of ``|F| / (m g)`` and of ``|tau| / (m g h)``, ``h`` the humanoid's standing pelvis height."""
from __future__ import annotations

from pathlib import Path

import numpy as np


def plot_curves(npz: Path, png: Path, title: str, fps: float, error_limit: float = 0.5) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from physaug.io.atomic import atomic_write

    z = np.load(npz)
    t = np.arange(len(z["body_error"])) / fps
    fig, ax = plt.subplots(2, 1, figsize=(6.4, 4.0), sharex=True)
    ax[0].plot(t, 100 * z["body_error"], color="#d62728", label="body-position error (world)")
    ax[0].plot(t, 100 * z["mpjpe"], color="#1f77b4", label="MPJPE (root-aligned)")
    ax[0].axhline(100 * error_limit, color="0.5", ls="--", lw=0.8, label="failure limit")
    ax[0].set_ylabel("cm")
    ax[0].set_ylim(0, max(60.0, 100 * float(np.max(z["body_error"])) * 1.05))
    ax[0].legend(fontsize=7, loc="upper left")
    ax[0].set_title(title, fontsize=9)
    ax[1].plot(t, z["reward"], color="k")
    ax[1].set_ylabel("reward")
    ax[1].set_ylim(0, 1)
    ax[1].set_xlabel("s")
    fig.tight_layout()

    def w(p):
        fig.savefig(p, format="png", dpi=80)

    try:
        atomic_write(png, w)
    finally:
        plt.close(fig)
    return png


def _retries(row: dict) -> str:
    """The retries of a clip, and whether a fallback attempt was made (and kept)."""
    n = str(row.get("retries", 0))
    fb = row.get("fallback")
    if fb:
        n += ", fallback " + ("kept" if fb.get("used") else "not kept")
    return n


def _assist_cell(row: dict) -> str:
    """A clip's root assist, mean / max of |F| / (m g) and of |tau| / (m g h) (0 / 0 without residual forces)."""
    f = (row.get("residual_force_bw_mean", 0.0), row.get("residual_force_bw_max", 0.0))
    t = (row.get("residual_torque_bwh_mean", 0.0), row.get("residual_torque_bwh_max", 0.0))
    return f"{f[0]:.3f} / {f[1]:.3f} | {t[0]:.3f} / {t[1]:.3f}"


def assist_line(rows: list[dict]) -> str:
    """The run's root assist in words: "none" when no clip had one, else the means over the clips and the largest
    per-clip max, in body weights (force) and body weight x standing pelvis height (torque)."""
    fmax = max((float(r.get("residual_force_bw_max", 0.0)) for r in rows), default=0.0)
    tmax = max((float(r.get("residual_torque_bwh_max", 0.0)) for r in rows), default=0.0)
    if fmax == 0.0 and tmax == 0.0:
        return "none"
    fm = float(np.mean([r.get("residual_force_bw_mean", 0.0) for r in rows]))
    tm = float(np.mean([r.get("residual_torque_bwh_mean", 0.0) for r in rows]))
    return (f"|F| {fm:.3f} body weights mean (max {fmax:.3f}), |tau| {tm:.3f} body weight x pelvis height mean "
            f"(max {tmax:.3f})")


def _summary(rows: list[dict]) -> list[str]:
    """The mean of each plausibility figure over ``rows``, input against output, with the direction that is better
    and a plain verdict (:func:`physaug.evaluate.correction.verdicts`)."""
    from physaug.evaluate.correction import verdicts

    def mean(side):
        keys = set.intersection(*(set(r[side]) for r in rows))
        return {k: float(np.mean([r[side][k] for r in rows])) for k in keys}

    g = [r["g_mpjpe_m"] for r in rows if "g_mpjpe_m" in r]
    out = ["## Plausibility, input against output", "",
           "Means over the corrected clips. Lower is better for every figure; \"same\" is within 5 % (or 0.2 "
           "in the figure's unit, 0.02 for the ratio).", "",
           "| figure | input | output | verdict |", "|---|---|---|---|"]
    out += [f"| {label} | {b:.2f} | {a:.2f} | {v} |" for label, b, a, v in verdicts(mean("before"), mean("after"))]
    if g:
        out += ["", f"Global MPJPE of the output against its input (world frame, no alignment): "
                    f"{100 * float(np.mean(g)):.1f} cm mean (lower is better)."]
    return out + [""]


def write_report(out: str | Path) -> Path:
    """(Re)write ``out/report.md`` from the manifest and the curves."""
    from physaug.io.atomic import atomic_write_text
    from physaug.io.manifest import read_manifest

    out = Path(out)
    rows = read_manifest(out / "manifest.jsonl")
    ok = [r for r in rows if r.get("status") == "ok"]
    rej = [r for r in rows if r.get("status") == "rejected"]
    lines = ["# physaug correct: run report", ""]
    if ok:
        succ = [r for r in ok if r["success"]]
        dur = sum(r["duration_s"] for r in ok)
        wall = sum(r["wall_s"] for r in ok)
        lines += [f"clips: {len(ok)} corrected ({len(succ)} successes, {len(ok) - len(succ)} failures), "
                  f"{len(rej)} rejected; {dur:.1f} s of motion in {wall:.1f} s of tracking "
                  f"(realtime factor {dur / max(wall, 1e-9):.2f}); residual root forces: {assist_line(ok)}", ""]
        real = any("before_real_floor" in r for r in ok)  # --input-floor: each motion on the floor it stands on
        lines += _summary(ok)
        lines += ["## Clips", "",
                  "Each figure is the input's -> the written output's, at the source's frame rate, each motion on its "
                  "own floor (the reference judge's definitions); lower is better for all of them.", "",
                  "| clip | success | failed at (s) | retries | reward | global MPJPE (cm) | MPJPE root-aligned (cm) | "
                  "skate mm/frame | skate ratio | jerk ratio | pen. mm | float mm | "
                  + ("pen. mm, real floors | " if real else "") + "assist F/mg mean / max | assist tau/mgh mean / max | "
                  "wall s |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|" + ("---|" if real else "") + "---|---|---|"]
        for r in ok:
            b, a = r["before"], r["after"]
            rf = ""
            if real:
                br, ar = r.get("before_real_floor"), r.get("after_real_floor")
                rf = f"{br['penetration_mm']:.2f} -> {ar['penetration_mm']:.2f} | " if br and ar else "- | "
            ff = "-" if r["failed_frame"] is None else f"{r['failed_frame'] / r['fps']:.2f}"
            g = r.get("g_mpjpe_m", float("nan"))
            lines.append(f"| {r['output']} | {'yes' if r['success'] else 'no: ' + str(r.get('why', ''))} | {ff} | "
                         f"{_retries(r)} | {r['reward_mean']:.3f} | {100 * g:.1f} | {100 * r['mpjpe_m']:.1f} | "
                         f"{b['skate_mm_per_frame']:.2f} -> {a['skate_mm_per_frame']:.2f} | "
                         f"{b['skate_ratio']:.2f} -> {a['skate_ratio']:.2f} | {r.get('jerk_ratio', float('nan')):.2f} | "
                         f"{b['penetration_mm']:.2f} -> {a['penetration_mm']:.2f} | "
                         f"{b['floating_mm']:.1f} -> {a['floating_mm']:.1f} | {rf}{_assist_cell(r)} | "
                         f"{r['wall_s']:.1f} |")
        lines += ["", "## Error curves", ""]
        for r in ok:
            npz = out / r["curves"]
            if not npz.exists():
                continue
            png = npz.with_suffix(".png")
            if not png.exists() or png.stat().st_mtime < npz.stat().st_mtime:
                plot_curves(npz, png, f"{r['output']} ({'success' if r['success'] else 'failure'})", r["fps"])
            lines.append(f"![{r['output']}]({png.relative_to(out).as_posix()})")
    if rej:
        lines += ["", "## Rejected inputs", ""] + [f"- `{r['source']}`: {r['error']}" for r in rej]
    lines += ["", "Overlay a clip on its input: `physaug show INPUT OUT/CLIP --colors generated,corrected "
              "--labels input,corrected --out clip.gif` (blue: input, red: corrected).", ""]
    return atomic_write_text(out / "report.md", "\n".join(lines))
