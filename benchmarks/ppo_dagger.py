"""Benchmark: DAgger with the sampling corrector as the expert, on the PPO kick task.

Behaviour cloning from the corrector's own trajectories (benchmarks/ppo_bc.py) gives policies that
fall sooner than the zero action: off the expert's states their errors compound. DAgger
(physaug.physics.ppo.bc.dagger) has the corrector label the states the policy itself visits, round by
round. On the kick task's physics (``--config``, default configs/ppo/hdm05_kick_240hz.toml), with
``--motions`` IK kicks from the training actors as training references and HDM05 actor tr's
kickLFront1Reps takes held out, prints ``name: value`` lines:

  heldout_zero_action_mean_reward    the PD targets plus feed-forward alone
  dagger_r<k>_pairs                  expert pairs after round k (round 0: the corrector's own trajectories)
  dagger_r<k>_train_mean_reward      the policy fitted after round k, on the training references
  dagger_r<k>_heldout_mean_reward    ... and on the held-out takes (deterministic, from frame 0)
  dagger_r<k>_heldout_fall_frames    where each held-out take falls (None: no fall)
  dagger_seconds                     wall time of the expert's labelling, all rounds
Usage: python benchmarks/ppo_dagger.py [--motions 30] [--rounds 4] [--every 3] [--steps 3] [--epochs 20]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--motions", type=int, default=30)
    ap.add_argument("--rounds", type=int, default=4)
    ap.add_argument("--every", type=int, default=3)
    ap.add_argument("--steps", type=int, default=3)
    ap.add_argument("--epochs", type=int, default=20)
    ap.add_argument("--config", type=Path, default=ROOT / "configs" / "ppo" / "hdm05_kick_240hz.toml")
    ap.add_argument("--mpc", default="{}", help="JSON dict of MPCConfig overrides for the expert")
    ap.add_argument("--save", type=Path, help="write the best policy here (a policy file for physaug correct --method ppo)")
    args = ap.parse_args()
    import json

    import torch

    import ppo as B
    from physaug.augment.ik import load_spec
    from physaug.humanoid import build_humanoid
    from physaug.physics.env import OBS_DIM
    from physaug.physics.ppo.bc import collect, dagger
    from physaug.physics.ppo.correct import save_policy, track
    from physaug.physics.ppo.policy import ActorCritic
    from physaug.physics.ppo.sources import ClipSource, IKSource
    from physaug.physics.ppo.train import load_config

    mpc = json.loads(args.mpc)
    cfg = load_config(args.config)
    env_cfg = cfg.env_dict()
    print(f"config: {args.config.name} sim_hz={cfg.sim_hz:g} feedforward={cfg.feedforward} "
          f"reference_feet={cfg.reference_feet} mpc_overrides={mpc} rounds={args.rounds} every={args.every} "
          f"steps={args.steps} epochs={args.epochs}", flush=True)
    train_m, held_m = B.kick_sets()
    hum = build_humanoid(None, height=cfg.height, mass=cfg.mass)
    held = ClipSource.from_motions(hum, held_m, feet=cfg.reference_feet).refs

    def make_ac():
        torch.manual_seed(cfg.seed)
        return ActorCritic(OBS_DIM, 45, cfg.hidden, init_log_std=cfg.init_log_std)

    z = track(B.zero_action(make_ac()), hum, held, env_cfg)
    print(f"heldout_zero_action_mean_reward: {np.mean([r.mean_reward for r in z]):.4f}", flush=True)
    src = IKSource(hum, train_m, load_spec(ROOT / "configs" / "ik" / "hdm05_kickLFront1Reps.toml"), seed=cfg.seed,
                   feet=cfg.reference_feet)
    refs = src.sample(args.motions)
    t0 = time.perf_counter()
    demos = collect(hum, refs, env_cfg, mpc_overrides=mpc, seed=0)
    print(f"bc_demo_success_rate: {demos.successes / demos.motions:.3f}")
    print(f"bc_demo_mean_reward: {demos.motion_rewards.mean():.4f}", flush=True)

    def report(row):
        k = row["round"]
        for key in ("pairs", "train_mse", "train_mean_reward", "train_fall_frame", "heldout_mean_reward",
                    "heldout_fall_frames"):
            v = row[key]
            print(f"dagger_r{k}_{key}: {v:.4f}" if isinstance(v, float) else f"dagger_r{k}_{key}: {v}", flush=True)

    best, data, rows = dagger(make_ac, hum, refs, env_cfg, demos=demos, rounds=args.rounds, every=args.every,
                              steps=args.steps, epochs=args.epochs, mpc_overrides=mpc, seed=0, eval_refs=held,
                              report=report)
    print(f"dagger_seconds: {data.seconds:.1f}")
    print(f"dagger_wall_s: {time.perf_counter() - t0:.1f}")
    print(f"dagger_best_heldout_mean_reward: {max(r['heldout_mean_reward'] for r in rows):.4f}")
    if args.save:
        save_policy(args.save, best, env_cfg, {"height": cfg.height, "mass": cfg.mass, "skeleton": None},
                    {"source": {"kind": "dagger", "motions": args.motions, "rounds": args.rounds}})
        print(f"saved: {args.save}")


if __name__ == "__main__":
    main()
