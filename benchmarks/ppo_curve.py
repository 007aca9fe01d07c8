"""Plot a train-policy run's reward curve (training and held-out mean per-step reward vs wall time).

Usage: python benchmarks/ppo_curve.py RUN_DIR OUT.png   (prints `name: value` lines of the curve too)
"""
from __future__ import annotations

import csv
import math
import sys


def main() -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    run, png = sys.argv[1], sys.argv[2]
    rows = list(csv.DictReader(open(f"{run}/progress.csv")))
    h = [float(r["wall_s"]) / 3600 for r in rows]
    tr = [float(r["reward_per_step"]) for r in rows]
    ev = [(float(r["wall_s"]) / 3600, float(r["eval/mean_reward"])) for r in rows
          if r["eval/mean_reward"] not in ("", "nan") and not math.isnan(float(r["eval/mean_reward"]))]
    fig, ax = plt.subplots(figsize=(6, 3.2), dpi=100)
    k = 10
    sm = [sum(tr[max(0, i - k + 1):i + 1]) / len(tr[max(0, i - k + 1):i + 1]) for i in range(len(tr))]
    ax.plot(h, sm, label="training episodes, per step (10-iteration mean)")
    ax.plot([a for a, _ in ev], [b for _, b in ev], ".", ms=3, label="held-out tr kicks, per step over the clip")
    ax.axhline(0.7, color="k", lw=0.8, ls="--", label="0.7 (MotionAug's keep threshold)")
    ax.set_xlabel("training wall time (h), 2 shared cores")
    ax.set_ylabel("mean reward")
    ax.set_ylim(0, 1)
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    fig.savefig(png)
    for frac in (0.1, 0.25, 0.5, 0.75, 1.0):
        i = min(len(rows) - 1, int(frac * len(rows)) - 1)
        evs = [b for a, b in ev if a <= h[i]]
        print(f"at_{h[i]:.3f}_h: env_steps {rows[i]['env_steps']} train_reward {sm[i]:.4f} "
              f"heldout_last {evs[-1] if evs else float('nan'):.4f} heldout_best {max(evs) if evs else float('nan'):.4f}")


if __name__ == "__main__":
    main()
