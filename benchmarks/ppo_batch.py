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

``--sweep``: throughput only, 8 iterations of each shape in ``SWEEP`` (n_envs x n_steps, minibatch,
update threads), no held-out evaluation: ``sweep_<shape>_train_env_steps_per_s`` and its update share.
Usage: python benchmarks/ppo_batch.py [--minutes 10] [--sweep] [--out DIR]
"""
from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

SHAPES = {"envs64x64": (64, 64, 1), "envs256x32": (256, 32, 2)}  # n_envs, n_steps, torch threads
SWEEP = [(64, 64, 1024, 1), (128, 32, 1024, 1), (256, 16, 1024, 1), (128, 64, 2048, 1), (256, 32, 1024, 1),
         (256, 32, 1024, 2), (256, 32, 2048, 2)]  # n_envs, n_steps, minibatch, torch threads


def _config(n_envs, n_steps, minibatch, threads):
    from physaug.physics.ppo.train import load_config

    cfg = load_config(ROOT / "configs" / "ppo" / "hdm05_kick.toml")
    cfg.n_envs, cfg.n_steps, cfg.torch_threads = n_envs, n_steps, threads
    cfg.ppo.minibatch = minibatch
    return cfg


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--sweep", action="store_true", help="throughput of the SWEEP shapes only (8 iterations each)")
    ap.add_argument("--out", type=Path, default=Path("/tmp/physaug_ppo_batch"))
    args = ap.parse_args()

    import ppo as B

    from physaug.augment.ik import load_spec
    from physaug.humanoid import build_humanoid
    from physaug.physics.ppo.sources import ClipSource, IKSource
    from physaug.physics.ppo.train import train

    train_m, held_m = B.kick_sets()
    hum = build_humanoid(None)
    spec = load_spec(ROOT / "configs" / "ik" / "hdm05_kickLFront1Reps.toml")
    if args.sweep:
        for n_envs, n_steps, mb, threads in SWEEP:
            cfg = _config(n_envs, n_steps, mb, threads)
            cfg.total_steps, cfg.eval_every, cfg.ckpt_every = 8 * n_envs * n_steps, 10 ** 9, 10 ** 9
            out = args.out / "sweep"
            shutil.rmtree(out, ignore_errors=True)
            train(IKSource(hum, train_m, spec, seed=0, feet=cfg.reference_feet), out, cfg, resume=False, progress=False, tensorboard=False)
            rate = B.loop_rates(out / "progress.csv")
            name = f"sweep_{n_envs}x{n_steps}_mb{mb}_threads{threads}"
            print(f"{name}_train_env_steps_per_s: {rate['train_env_steps_per_s']:.0f}")
            print(f"{name}_update_share: {rate['update_share']:.3f}", flush=True)
        return
    held = ClipSource.from_motions(hum, held_m, feet=_config(64, 64, 1024, 1).reference_feet).refs
    for name, (n_envs, n_steps, threads) in SHAPES.items():
        cfg = _config(n_envs, n_steps, 1024, threads)
        cfg.max_minutes = args.minutes
        cfg.eval_every = max(1, int(5 * 4096 / (n_envs * n_steps) + 0.5))  # about every 20 k steps
        out = args.out / name
        shutil.rmtree(out, ignore_errors=True)
        train(IKSource(hum, train_m, spec, seed=cfg.seed, feet=cfg.reference_feet), out, cfg, eval_refs=held, progress=False,
              tensorboard=False)
        rate = B.loop_rates(out / "progress.csv")
        ev = [(float(r["wall_s"]), float(r["eval/mean_reward"])) for r in rate["rows"]
              if r["eval/mean_reward"] not in ("", "nan")]
        print(f"{name}_train_env_steps_per_s: {rate['train_env_steps_per_s']:.0f}")
        print(f"{name}_update_share: {rate['update_share']:.3f}")
        print(f"{name}_env_steps: {rate['env_steps']}")
        if ev:
            w, m = max(ev, key=lambda x: x[1])
            print(f"{name}_best_heldout_mean_reward: {m:.4f}")
            print(f"{name}_best_heldout_at_minutes: {w / 60:.1f}")
        sys.stdout.flush()


if __name__ == "__main__":
    main()
