"""``physaug train-policy --spec SPEC --source ik|cvae|clips FILES... --out DIR``: train a PPO imitation policy.

Each episode's reference comes from the motion source: ``clips`` (the FILES
themselves), ``ik`` (new motions by the IK augmenter from FILES with the class
spec, the paper's setting) or ``cvae`` (new motions from a trained CVAE,
``--cvae MODEL --label LABEL``). ``--eval FILES`` are tracked every few
iterations (held-out mean per-step reward, success, MPJPE). Writes
``DIR/ckpt.pt`` (resumes there when rerun), ``DIR/policy.pt``, ``DIR/best.pt``,
``DIR/progress.csv``, TensorBoard logs in ``DIR/tb`` and ``DIR/run.json``. The PPO is
stable-baselines3's (the ``learn`` extra) on all environments of one batched
``StreamEnv``; policy files hold the exported network that ``physaug correct
--method ppo --policy FILE`` runs. See docs/ppo.md.
"""
from __future__ import annotations

import argparse

NAME = "train-policy"
HELP = ("train a PPO imitation policy (the paper's physics corrector) on a stream of generated motions, with "
        "stable-baselines3's PPO on the batched environment")
ORDER = 62


def add_arguments(p: argparse.ArgumentParser) -> None:
    from physaug.commands import add_quiet, tuning_group

    p.add_argument("files", nargs="*", metavar="FILE", help="source motions (clips / IK sources)")
    p.add_argument("--source", choices=["ik", "cvae", "ik+cvae", "clips"], default="ik",
                   help="motion source (ik+cvae: half IK motions of FILES, half CVAE samples)")
    p.add_argument("--spec", help="IK class spec: a TOML file or a shipped name, e.g. hdm05_kickLFront1Reps (--source ik)")
    p.add_argument("--cvae", help="trained CVAE model (--source cvae)")
    p.add_argument("--label", help="class label for the CVAE (--source cvae)")
    p.add_argument("--eval", nargs="*", default=[], metavar="FILE", help="held-out motions tracked during training")
    p.add_argument("--config", help="training config: a TOML file or a shipped name (hdm05_kick, hdm05_kick_240hz, ...)")
    p.add_argument("--out", required=True, help="output folder (resumed from when it holds ckpt.pt)")
    p.add_argument("--minutes", type=float, help="stop after this much training wall time")
    p.add_argument("--seed", type=int, help="seed (overrides the config)")
    p.add_argument("--skeleton", help="ASF file for AMC inputs (default: found beside each AMC)")
    p.add_argument("--fresh", action="store_true", help="ignore an existing checkpoint in --out")
    add_quiet(p)
    t = tuning_group(p, "override the training config's settings")
    t.add_argument("--steps", type=int, help="total environment steps (overrides the config)")
    t.add_argument("--envs", type=int, help="environments (overrides the config)")
    t.add_argument("--threads", type=int, help="physics threads (overrides the config)")
    t.add_argument("--residual", choices=["none", "learned", "pd", "pd_scaled", "pd_refine"],
                   help="root assist (default: the config's, none): MotionAug's PD-residual root wrench (pd, pd_scaled, "
                        "pd_refine) or a learned one; it makes motions less physical (docs/ppo.md)")
    t.add_argument("--residual-force", action="store_true", help="the learned root wrench (--residual learned)")
    t.add_argument("--assist-schedule", metavar="SCHEDULE",
                   help="the assist's scale over training: constant, constant:S or linear:START:END")
    t.add_argument("--feedforward", action=argparse.BooleanOptionalAction, default=None,
                   help="add the reference's inverse-dynamics feed-forward to the PD targets (default: the config's)")


def run(args: argparse.Namespace) -> int:
    import dataclasses

    from physaug.errors import ValidationError
    from physaug.humanoid import build_humanoid
    from physaug.io import load_motion
    from physaug.physics.ppo.sources import ClipSource, CVAESource, IKSource, MixedSource
    from physaug.physics.ppo.train import TrainConfig, load_config, train

    cfg = load_config(args.config) if args.config else TrainConfig()
    if args.steps is not None:
        cfg.total_steps = args.steps
    if args.minutes is not None:
        cfg.max_minutes = args.minutes
    if args.envs is not None:
        cfg.n_envs = args.envs
    if args.threads is not None:
        cfg.nthread = args.threads
    if args.seed is not None:
        cfg.seed = args.seed
    if args.residual_force and args.residual not in (None, "learned"):
        raise ValidationError(f"train-policy: --residual-force is --residual learned, not --residual {args.residual}")
    if args.residual or args.residual_force:
        cfg.residual = args.residual or "learned"
    if args.assist_schedule is not None:
        from physaug.physics.assist import AssistSchedule

        AssistSchedule.parse(args.assist_schedule, "train-policy --assist-schedule")
        cfg.assist_schedule = args.assist_schedule
    if args.feedforward is not None:
        cfg.actuation = dataclasses.replace(cfg.actuation, feedforward=bool(args.feedforward))
    hum = build_humanoid(None, height=cfg.height, mass=cfg.mass)
    motions = [load_motion(f, skeleton=args.skeleton) for f in args.files]
    if args.source == "clips":
        if not motions:
            raise ValidationError("train-policy --source clips: give the clips as FILES")
        src = ClipSource.from_motions(hum, motions, fps=cfg.actuation.control_hz, seed=cfg.seed, feet=cfg.actuation.reference_feet)
    else:
        parts, kinds = [], args.source.split("+")
        if "ik" in kinds:
            if not args.spec:
                raise ValidationError(f"train-policy --source {args.source} needs --spec")
            if not motions:
                raise ValidationError(f"train-policy --source {args.source}: give the IK source motions as FILES")
            from physaug.augment.ik import load_spec
            from physaug.resources import find_config

            spec = load_spec(find_config(args.spec, "ik", "IK spec"))
            parts.append(IKSource(hum, motions, spec, fps=cfg.actuation.control_hz, seed=cfg.seed,
                                  feet=cfg.actuation.reference_feet))
        if "cvae" in kinds:
            if not (args.cvae and args.label):
                raise ValidationError(f"train-policy --source {args.source} needs --cvae MODEL and --label LABEL")
            parts.append(CVAESource(hum, args.cvae, args.label, fps=cfg.actuation.control_hz, seed=cfg.seed,
                                    skeleton=motions[0].skeleton if motions else None,
                                    feet=cfg.actuation.reference_feet))
        src = parts[0] if len(parts) == 1 else MixedSource(parts)
    ev = ClipSource.from_motions(hum, [load_motion(f, skeleton=args.skeleton) for f in args.eval],
                                 fps=cfg.actuation.control_hz, feet=cfg.actuation.reference_feet).refs if args.eval else None
    s = train(src, args.out, cfg, eval_refs=ev, resume=not args.fresh, progress=not args.quiet,
              describe=src.describe())
    best = s["best_eval_mean_reward"]
    print(f"train-policy: {s['iterations']} iterations, {s['env_steps']} env steps, {s['wall_s'] / 60:.1f} min"
          + (f", best held-out mean reward {best:.3f}" if ev else "") + f" -> {args.out}/policy.pt")
    return 0
