"""Where a PPO kick policy's held-out reward goes: the same policy on the motions it trained on and on others.

For each checkpoint of a finished ``benchmarks/ppo.py`` run (default: ``best.pt`` and ``ckpt.pt``, the best
held-out policy and the last one), this runs the policy from frame 0 to the end of each clip of three sets:

* ``heldout``: the 5 held-out actor-tr takes (what ``benchmarks/ppo.py`` scores);
* ``train_takes``: 2 recorded takes of each training actor (bd, bk, dg, mm: the takes the IK source starts from);
* ``train_ik``: ``--ik`` IK kicks made from each of those 8 takes, in the same order (the run's own spec, feet
  mode, speeds and recorded-take fraction, with another seed than the run's, so new motions of the same kind),
  so that each IK kick is paired with the recorded take it is made from. (Before 2026-12-22 this set was 8
  kicks of the training source's first draw, which are all made from one take, HDM_bd_kickLFront1Reps_001:
  the IK source draws one take for each batch of 8 motions.)

with the policy's deterministic (mean) action and, with ``--stochastic N``, with sampled actions for N seeds. It
prints ``name: value`` lines: ``<ckpt>_<set>_mean_reward`` (mean per-step reward, eqs. 14-17, the steps after a
fall count 0, in the run's ``reward_joints`` reading; ``..._sum_reading`` / ``..._mean_reading``: in each),
``<ckpt>_<set>_no_fall`` (fraction of clips tracked to the end), ``<ckpt>_<set>_pose_factor``,
``<ckpt>_<set>_fell_at`` and ``<ckpt>_<set>_clip_rewards`` (clip by clip, in the order of ``<set>_sources``), then the same
for the zero action (``zero_<set>_...``: the policy's mean set to 0, the PD targets and feed-forward alone).
Nothing is trained.

Usage: python benchmarks/ppo_gap.py --run out/ppo/kick_ik [--ckpt best.pt ckpt.pt] [--ik 1] [--stochastic 2]
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))


def _line(name: str, res) -> None:
    print(f"{name}_mean_reward: {np.mean([r.mean_reward for r in res]):.4f}")
    for j in ("sum", "mean"):  # the same runs in each joint reading of the reward (physaug.physics.rewards)
        print(f"{name}_mean_reward_{j}_reading: {np.mean([r.readings[j] for r in res]):.4f}")
    print(f"{name}_no_fall: {np.mean([r.fell_at is None for r in res]):.3f}")
    print(f"{name}_pose_factor: {np.mean([r.terms['pose'] for r in res]):.4f}")
    # clip by clip, in the order of ``<set>_sources``: the control frame of the fall ("-": none), and the reward
    print(f"{name}_fell_at: {' '.join('-' if r.fell_at is None else str(r.fell_at) for r in res)}")
    print(f"{name}_clip_rewards: {' '.join(f'{r.mean_reward:.3f}' for r in res)}")


def gap_takes(train_m) -> list:
    """The training actors' recorded takes scored as ``train_takes``: the first and fourth of each actor's."""
    by_actor: dict = {}
    for m in train_m:
        by_actor.setdefault(m.actor, []).append(m)
    return [v[i] for v in by_actor.values() for i in (0, 3)]


def ik_source_config(src_cfg: dict) -> dict:
    """The IK source's settings of a run's recorded source (run.json's ``config.source``): the source itself, or the
    primary of a mix (benchmarks/ppo.py --mix, sources.MixSource); any other kind is a ValueError."""
    if src_cfg.get("kind") == "mix":
        src_cfg = src_cfg["primary"]
    if src_cfg.get("kind") != "ik":
        raise ValueError(f"trained on a {src_cfg.get('kind')!r} source; the gap needs the IK source")
    return src_cfg


def gap_sets(hum, train_m, held_m, src_cfg: dict, ik_per_take: int = 1, ik_seed: int = 123) -> dict:
    """The three sets of references, by name; ``train_ik`` has ``ik_per_take`` IK kicks of each ``train_takes``
    take, take by take, made as the run's source (``src_cfg``, run.json's ``config.source``) makes them."""
    from physaug.augment.ik import spec_from_dict
    from physaug.physics.ppo.sources import ClipSource, IKSource

    src_cfg = ik_source_config(src_cfg)
    feet = src_cfg.get("feet", "source")
    # the run's own class spec, as recorded (its file path is provenance, not a spec key)
    ik_spec = spec_from_dict({k: v for k, v in src_cfg["spec"].items() if k != "path"},
                             path=src_cfg["spec"].get("path"))
    takes = gap_takes(train_m)
    ik = []
    for m in takes:  # one source per take: the IK source draws one take for each batch, so a shared one would not pair
        ik.extend(IKSource(hum, [m], ik_spec, seed=ik_seed, feet=feet, speed=tuple(src_cfg.get("speed", (1.0, 1.0))),
                           clip_fraction=float(src_cfg.get("clip_fraction", 0.0))).sample(ik_per_take))
    return {"heldout": ClipSource.from_motions(hum, held_m, feet=feet).refs,
            "train_takes": ClipSource.from_motions(hum, takes, feet=feet).refs,
            "train_ik": ik}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--run", type=Path, required=True, help="a train-policy run folder (run.json, best.pt, ckpt.pt)")
    ap.add_argument("--ckpt", nargs="+", default=["best.pt", "ckpt.pt"], help="checkpoints of the run to score")
    ap.add_argument("--ik", type=int, default=1, help="IK kicks of each of the 8 recorded takes to score")
    ap.add_argument("--ik-seed", type=int, default=123, help="seed of those IK kicks (not the run's)")
    ap.add_argument("--stochastic", type=int, default=0, help="also score N seeds of sampled actions")
    args = ap.parse_args(argv)

    import ppo as B  # benchmarks/ppo.py: the kick sets and the zero action, as it scores them

    kick_sets, zero_action = B.kick_sets, B.zero_action

    from physaug.humanoid import build_humanoid
    from physaug.physics.ppo.correct import load_policy, track

    if not (args.run / "run.json").is_file():
        raise SystemExit(f"{args.run}: no run.json here; give a train-policy run folder (benchmarks/ppo.py --out DIR: "
                         f"DIR/kick_ik)")
    if args.ik < 1:
        ap.error("--ik must be at least 1")
    src_cfg = json.loads((args.run / "run.json").read_text())["config"]["source"]
    try:  # before the takes are loaded: a run of another source is one line naming the folder
        ik_source_config(src_cfg)
    except ValueError as e:
        raise SystemExit(f"{args.run}: {e}")
    train_m, held_m = kick_sets()
    hum = build_humanoid(None)
    sets = gap_sets(hum, train_m, held_m, src_cfg, ik_per_take=args.ik, ik_seed=args.ik_seed)
    print(f"run: {args.run}")
    for name, refs in sets.items():
        print(f"{name}_clips: {len(refs)}")
        print(f"{name}_sources: {' '.join(Path(str(r.source)).stem for r in refs)}")
    for k, ck in enumerate(args.ckpt):
        b = load_policy(args.run / ck)
        tag = Path(ck).stem
        for name, refs in sets.items():
            _line(f"{tag}_{name}", track(b.ac, hum, refs, b.env))
            for s in range(args.stochastic):
                _line(f"{tag}_{name}_stochastic{s + 1}", track(b.ac, hum, refs, b.env, deterministic=False, seed=s + 1))
        if k == 0:
            for name, refs in sets.items():
                _line(f"zero_{name}", track(zero_action(b.ac), hum, refs, b.env))
    return 0


if __name__ == "__main__":
    sys.exit(main())
