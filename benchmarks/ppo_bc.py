"""Benchmark: the sampling corrector as an expert for the PPO kick task, and behaviour cloning from it.

On the PPO kick task's physics and references (``--config``, default
configs/ppo/hdm05_kick_240hz.toml; humanoid 1.70 m, 70 kg; held out: HDM05 actor tr's
kickLFront1Reps takes), prints ``name: value`` lines:

  heldout_mpc_mean_reward     the sampling corrector (MPCTracker, default knobs, no start-state shift)
                              tracking the held-out takes: mean per-step paper reward, what a
                              look-ahead planner reaches on this task
  heldout_mpc_success_rate    its successes (no fall, body error < 0.5 m)
  heldout_zero_action_mean_reward  the PD targets plus feed-forward alone
  bc_pairs, bc_demo_mean_reward, bc_collect_s   demonstrations: the corrector on ``--motions`` IK kicks
                              from the training actors' takes (configs/ik/hdm05_kickLFront1Reps.toml)
  bc_heldout_mean_reward_e<E> a policy cloned from them for E epochs (physaug.physics.ppo.bc.clone),
                              tracking the held-out takes deterministically
Usage: python benchmarks/ppo_bc.py [--motions 30] [--config FILE] [--mpc '{"mppi_temperature": 1.0}']
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--motions", type=int, default=30)
    ap.add_argument("--epochs", type=int, nargs="*", default=[5, 20, 50])
    ap.add_argument("--config", type=Path, default=ROOT / "configs" / "ppo" / "hdm05_kick_240hz.toml")
    ap.add_argument("--mpc", default="{}", help="JSON dict of MPCConfig overrides for the corrector (expert and bound)")
    args = ap.parse_args()
    import json

    mpc = json.loads(args.mpc)

    import torch

    import ppo as B
    from physaug.augment.ik import load_spec
    from physaug.humanoid import build_humanoid
    from physaug.physics.env import OBS_DIM
    from physaug.physics.ppo.bc import clone, collect
    from physaug.physics.ppo.correct import track
    from physaug.physics.ppo.policy import ActorCritic
    from physaug.physics.ppo.sources import ClipSource, IKSource
    from physaug.physics.ppo.train import load_config

    cfg = load_config(args.config)
    env_cfg = cfg.env_dict()
    print(f"config: {args.config.name} sim_hz={cfg.sim_hz:g} feedforward={cfg.feedforward} "
          f"reference_feet={cfg.reference_feet} mpc_overrides={mpc}")
    train_m, held_m = B.kick_sets()
    hum = build_humanoid(None, height=cfg.height, mass=cfg.mass)
    held = ClipSource.from_motions(hum, held_m, feet=cfg.reference_feet).refs
    ex = collect(hum, held, env_cfg, mpc_overrides=mpc, seed=1)
    print(f"heldout_mpc_mean_reward: {ex.motion_rewards.mean():.4f}")
    print(f"heldout_mpc_success_rate: {ex.successes / ex.motions:.3f}")
    print(f"heldout_mpc_s: {ex.seconds:.1f}")
    torch.manual_seed(cfg.seed)
    ac0 = ActorCritic(OBS_DIM, 45, cfg.hidden, init_log_std=cfg.init_log_std)
    z = track(B.zero_action(ac0), hum, held, env_cfg)
    print(f"heldout_zero_action_mean_reward: {np.mean([r.mean_reward for r in z]):.4f}")
    src = IKSource(hum, train_m, load_spec(ROOT / "configs" / "ik" / "hdm05_kickLFront1Reps.toml"), seed=cfg.seed,
                   feet=cfg.reference_feet)
    demos = collect(hum, src.sample(args.motions), env_cfg, mpc_overrides=mpc, seed=0)
    s = demos.summary()
    print(f"bc_pairs: {s['pairs']}")
    print(f"bc_demo_success_rate: {s['successes'] / s['motions']:.3f}")
    print(f"bc_demo_mean_reward: {s['mean_reward']:.4f}")
    print(f"bc_collect_s: {s['seconds']:.1f}")
    print(f"bc_action_rms_rad: {np.sqrt(np.mean(demos.act.astype(float) ** 2)):.4f}")
    for e in args.epochs:
        torch.manual_seed(cfg.seed)
        ac = ActorCritic(OBS_DIM, 45, cfg.hidden, init_log_std=cfg.init_log_std)
        st = clone(ac, demos, epochs=e)
        res = track(ac, hum, held, env_cfg)
        print(f"bc_train_mse_e{e}: {st['loss_last']:.5f}")
        print(f"bc_heldout_mean_reward_e{e}: {np.mean([r.mean_reward for r in res]):.4f}")
        print(f"bc_heldout_fall_frames_e{e}: {[r.fell_at for r in res]}")


if __name__ == "__main__":
    main()
