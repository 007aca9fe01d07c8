"""``physaug correct FILES... --out DIR``: correct motions by physics (sampling-based tracking MPC, no training).

Writes one corrected file per clip (the source's format by default), named by its
path relative to the inputs' common folder (a clip that is not a success as
``NAME.failed.EXT``, or not at all with ``--drop-failed``), its per-frame curves
(``DIR/curves/<name>.npz``: reward, body-position error, MPJPE, qpos), a manifest
row (``DIR/manifest.jsonl``: success, why not, errors, plausibility before/after),
``DIR/run.json`` and ``DIR/report.md`` with error-curve PNGs. Resumable; one run
per folder at a time. Exit status: 0 every clip succeeded, 1 none did, 3 some did.
See docs/correct.md.
"""
from __future__ import annotations

import argparse

from physaug.commands import add_batch_arguments, add_input_limits, tuning_group

NAME = "correct"
HELP = "correct motions by physics: a simulated humanoid tracks them with a sampling-based MPC (no training)"
ORDER = 60


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("files", nargs="+", metavar="FILE", help="motions (.amc, .bvh, .npz)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--method", choices=["mpc", "ppo"], default="mpc",
                   help="corrector: mpc (sampling, no training) or ppo (a policy from physaug train-policy)")
    p.add_argument("--policy", metavar="CKPT", help="trained policy for --method ppo: a file (DIR/policy.pt, best.pt, ...) "
                   "or a shipped name (hdm05_kick)")
    p.add_argument("--ray-address", metavar="ADDR",
                   help="spread the clips over a Ray cluster (ADDR, 'auto', or 'local' for a local Ray)")
    p.add_argument("--workers", type=int, default=1,
                   help="local worker processes (the physics threads are split among them); with "
                        "--ray-address local: Ray CPUs")
    p.add_argument("--seed", type=int, default=0, help="random seed (clip seeds mix it with the file name)")
    p.add_argument("--input-floor", type=float, metavar="M",
                   help="height (m, up axis) of the floor the inputs were captured on, where it is known: 0 for "
                        "HDM05 and CMU (checked against their C3D markers). The manifest and report then also score "
                        "input and output against the floor each stands on (before_real_floor / after_real_floor)")
    p.add_argument("--drop-failed", action="store_true",
                   help="write no file for a clip that is not a success (default: NAME.failed.EXT)")
    p.add_argument("--format", choices=["same", "amc", "bvh", "npz"], default="same", help="output format")
    p.add_argument("--checkpoint-every", type=float, default=60.0, metavar="S",
                   help="seconds between the checkpoints of a clip being corrected (OUT/.partial/), from which a "
                        "killed run resumes it; 0: at every replanning (default: 60)")
    p.add_argument("--no-checkpoint", action="store_true", help="save no checkpoints inside clips")
    p.add_argument("--skeleton", help="ASF file for AMC input (default: found beside each AMC)")
    p.add_argument("--drop-first", choices=["auto", "yes", "no"], default="auto",
                   help="drop frame 1 (auto: BVH files whose frame 1 is the rest T-pose)")
    add_batch_arguments(p)
    t = tuning_group(p, "the corrector's settings (docs/correct.md); the defaults are the benchmarked ones")
    t.add_argument("--fps", type=float, default=30.0, help="control rate (Hz); the corrected motions are written at the source's frame rate")
    t.add_argument("--sim-hz", type=float, default=240.0, help="physics rate (Hz)")
    # defaults: MPCConfig's (tests/test_correct.py checks that they agree)
    t.add_argument("--samples", type=int, default=32, help="MPC rollouts per replanning")
    t.add_argument("--horizon", type=int, default=10, help="MPC horizon (control steps)")
    t.add_argument("--replan-every", type=int, default=1, help="control steps executed per plan (2 is twice as fast)")
    t.add_argument("--sigma", type=float, default=0.06, help="knot noise (rad)")
    t.add_argument("--retries", type=int, default=6,
                   help="after a failure, go back 1.5 s and replan with fresh noise and 64 samples, at most this "
                        "many times per clip (0: never)")
    t.add_argument("--threads", type=int, default=2, help="mujoco.rollout threads")
    t.add_argument("--no-feedforward", action="store_true", help="no mj_inverse feed-forward")
    t.add_argument("--reference-feet", choices=["contact", "source"], default="contact",
                   help="reference feet: flattened and put on the floor in stance (contact, default) or as the "
                        "source's foot joints with one global floor offset (source)")
    t.add_argument("--set", action="append", default=[], metavar="KNOB=VALUE", dest="knobs",
                   help="any other MPCConfig knob (docs/correct.md, 'Knobs'), the value in JSON; repeatable, e.g. "
                        "--set prune_steps=[] (no pruning of the samples: ~1.3-1.5x slower) or --set w_body=100 --set sigma=0.12")
    add_input_limits(p)
    p.add_argument("--map", metavar="M.toml", help="joint map onto the humanoid (physaug map FILE --map M.toml shows it)")


def parse_knobs(items) -> dict:
    """``["w_body=100", "cone=\"elliptic\""]`` -> ``{"w_body": 100, "cone": "elliptic"}`` (JSON values; a bare
    word is taken as a string)."""
    from physaug.commands import parse_key_values

    return parse_key_values(items, "correct --set", bare_words=True)


def run(args: argparse.Namespace) -> int:
    from physaug.commands import input_limits
    from physaug.physics.mpc import MPCConfig
    from physaug.correction.runner import correct_files

    from physaug.io.jointmap import use_joint_map

    use_joint_map(args.map)
    kw = {"control_hz": args.fps, "sim_hz": args.sim_hz, "reference_feet": args.reference_feet}
    for k in ("samples", "horizon", "replan_every", "sigma", "retries"):
        v = getattr(args, k)
        if v is not None:
            kw[k] = v
    if args.threads is not None:
        kw["nthread"] = args.threads
    if args.no_feedforward:
        kw["feedforward"] = False
    kw.update(parse_knobs(args.knobs))
    cfg = MPCConfig.from_dict(kw)
    cfg.validate()
    drop = {"auto": None, "yes": True, "no": False}[args.drop_first]
    res = correct_files(args.files, args.out, config=cfg, seed=args.seed, method=args.method, fmt=args.format,
                        workers=args.workers, ray_address=args.ray_address, skeleton=args.skeleton, drop_first=drop,
                        progress=not args.quiet, policy=args.policy, input_floor=args.input_floor,
                        limits=input_limits(args), drop_failed=args.drop_failed, wait=args.wait,
                        checkpoint_every=None if args.no_checkpoint else args.checkpoint_every)
    tally = res["tally"]
    print(f"correct: {res['written']} corrected here, {res['rejected']} rejected here (report.md)")
    print(tally.line("correct", args.out))
    return tally.exit_code()
