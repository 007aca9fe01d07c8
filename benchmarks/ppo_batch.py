"""Benchmark: the PPO kick run's batch shape, 64 x 64 (the first config) against 256 x 32 (the current one).

Trains the kick policy (configs/ppo/hdm05_kick.toml, IK kicks from the bd, bk, dg, mm takes) for
``--minutes`` with each batch shape, one after the other on the same machine, and prints per shape
``name: value`` lines:

  <shape>_train_env_steps_per_s     env steps per second of the training loop (generation + rollout +
                                    update; held-out evaluation excluded), over the whole run
  <shape>_update_share              the update's share of that time
  <shape>_env_steps                 env steps trained
  <shape>_best_heldout_mean_reward  best held-out (actor tr) mean per-step reward seen
  <shape>_best_heldout_at_minutes   when

Both shapes use 4 epochs of 1024-sample minibatches (so the same gradient steps per sample); the
old shape runs the update on 1 torch thread, the new on 2.
Usage: python benchmarks/ppo_batch.py [--minutes 10] [--out DIR]
"""
from __future__ import annotations

import argparse
import csv
import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

SHAPES = {"envs64x64": (64, 64, 1), "envs256x32": (256, 32, 2)}  # n_envs, n_steps, torch threads


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--out", type=Path, default=Path("/tmp/physaug_ppo_batch"))
    args = ap.parse_args()

    import ppo as B

    from physaug.augment.ik import load_spec
    from physaug.humanoid import build_humanoid
    from physaug.physics.ppo.sources import ClipSource, IKSource
    from physaug.physics.ppo.train import load_config, train

    train_m, held_m = B.kick_sets()
    hum = build_humanoid(None)
    held = ClipSource.from_motions(hum, held_m).refs
    spec = load_spec(ROOT / "configs" / "ik" / "hdm05_kickLFront1Reps.toml")
    for name, (n_envs, n_steps, threads) in SHAPES.items():
        cfg = load_config(ROOT / "configs" / "ppo" / "hdm05_kick.toml")
        cfg.n_envs, cfg.n_steps, cfg.torch_threads = n_envs, n_steps, threads
        cfg.ppo.minibatch = 1024
        cfg.max_minutes = args.minutes
        cfg.eval_every = max(1, int(5 * 4096 / (n_envs * n_steps) + 0.5))  # about every 20 k steps
        out = args.out / name
        shutil.rmtree(out, ignore_errors=True)
        train(IKSource(hum, train_m, spec, seed=cfg.seed), out, cfg, eval_refs=held, progress=False,
              tensorboard=False)
        rows = list(csv.DictReader(open(out / "progress.csv")))
        body = rows[1:]  # the first iteration warms up
        tot = sum(float(r["rollout_s"]) + float(r["update_s"]) + float(r["gen_s"]) for r in body)
        n = float(rows[-1]["env_steps"]) - float(rows[0]["env_steps"])
        ev = [(float(r["wall_s"]), float(r["eval/mean_reward"])) for r in rows
              if r["eval/mean_reward"] not in ("", "nan")]
        print(f"{name}_train_env_steps_per_s: {n / tot:.0f}")
        print(f"{name}_update_share: {sum(float(r['update_s']) for r in body) / tot:.3f}")
        print(f"{name}_env_steps: {rows[-1]['env_steps']}")
        if ev:
            w, m = max(ev, key=lambda x: x[1])
            print(f"{name}_best_heldout_mean_reward: {m:.4f}")
            print(f"{name}_best_heldout_at_minutes: {w / 60:.1f}")
        sys.stdout.flush()


if __name__ == "__main__":
    main()
