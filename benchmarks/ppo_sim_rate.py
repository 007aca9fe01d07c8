"""How the physics rate bounds the PPO kick task: zero action on the held-out kicks at several rates.

The PPO environment drives the humanoid at 30 Hz with the PD targets of the reference (plus the
inverse-dynamics feed-forward, as the kick config) and simulates ``sim_hz / 30`` substeps per control
step. This script runs the **zero action** (the policy's mean set to 0: the PD targets and feed-forward
alone) from frame 0 on the 5 held-out actor-tr kicks, for each physics rate and reference-feet mode, and
prints ``name: value`` lines: the mean per-step reward (eqs. 14-17, steps after a fall count 0) and the
mean frame of the fall. Nothing is trained. Usage: python benchmarks/ppo_sim_rate.py [--rates 120 240 480]
[--ff-clips 0.5 1.0] (the feed-forward clamp, rad; names get an ``_ff<clip>`` suffix when more than one is given)
[--kv-caps 0 1] (the environment's servo damping cap, ``kv_cap``; names get a ``_kvcap<c>`` suffix when more than
one is given) [--ff-support off feasible] (the feed-forward carrying the body on the stance feet, contact
references only; ``_ffsup<mode>`` suffix) [--ramp 0 1] (servo goals held or ramped over each control step,
``ctrl_ramp``; ``_ramp<0|1>`` suffix when both are given)
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rates", type=float, nargs="+", default=[120.0, 240.0, 480.0])
    ap.add_argument("--config", type=Path, default=ROOT / "configs" / "ppo" / "hdm05_kick.toml")
    ap.add_argument("--ff-clips", type=float, nargs="+", help="feed-forward clamps to compare (default: the config's)")
    ap.add_argument("--kv-caps", type=float, nargs="+", help="servo damping caps to compare (default: the config's)")
    ap.add_argument("--feet", nargs="+", default=["source", "contact"], choices=["source", "contact"])
    ap.add_argument("--ff-support", nargs="+", default=None, choices=["off", "full", "feasible"],  # mpc.FF_SUPPORT_MODES
                    help="the feed-forward's support modes to compare (contact references only; default: the "
                         "config's; names get an _ffsup<mode> suffix when more than one is given)")
    ap.add_argument("--ramp", type=int, nargs="+", choices=[0, 1],
                    help="servo goals held (0) or ramped (1) over each control step (default: the config's)")
    args = ap.parse_args(argv)

    import ppo as B
    from physaug.humanoid import build_humanoid
    from physaug.physics.ppo.correct import track
    from physaug.physics.ppo.policy import ActorCritic
    from physaug.physics.ppo.sources import ClipSource
    from physaug.physics.ppo.stream import StreamEnv
    from physaug.physics.ppo.train import load_config

    cfg = load_config(args.config)
    _, held_m = B.kick_sets()
    hum = build_humanoid(None)
    sources = {feet: ClipSource.from_motions(hum, held_m, feet=feet).refs for feet in args.feet}
    clips = args.ff_clips or [cfg.ff_clip]
    caps = args.kv_caps or [cfg.kv_cap]
    probe = StreamEnv(hum, next(iter(sources.values()))[0], 1, residual_force=cfg.residual_force)  # sizes
    ac = B.zero_action(ActorCritic(probe.obs_dim, probe.act_dim, cfg.hidden))
    probe.close()
    sups = args.ff_support or [cfg.ff_support]
    ramps = args.ramp if args.ramp is not None else [int(cfg.ctrl_ramp)]
    for feet, held in sources.items():
        for hz, clip, cap, sup, ramp in [(hz, clip, cap, sup, ramp) for hz in args.rates for clip in clips
                                         for cap in caps for sup in sups for ramp in ramps]:
            if sup != "off" and feet != "contact":
                continue  # the support needs the contact reference's labels
            env = dict(cfg.env_dict(), sim_hz=float(hz), ff_clip=float(clip), kv_cap=float(cap), ff_support=sup,
                       ctrl_ramp=bool(ramp))
            res = track(ac, hum, held, env)
            name = (f"zero_action_{feet}_{int(hz)}hz" + (f"_ff{clip:g}" if len(clips) > 1 else "")
                    + (f"_kvcap{cap:g}" if len(caps) > 1 else "") + (f"_ffsup{sup}" if len(sups) > 1 else "")
                    + (f"_ramp{ramp}" if len(ramps) > 1 else ""))
            print(f"{name}_mean_reward: {np.mean([r.mean_reward for r in res]):.4f}")
            fell = [r.fell_at if r.fell_at is not None else r.qpos.shape[0] for r in res]
            print(f"{name}_mean_fall_frame: {np.mean(fell):.1f}")
            print(f"{name}_clips_without_fall: {sum(r.fell_at is None for r in res)}/{len(res)}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
