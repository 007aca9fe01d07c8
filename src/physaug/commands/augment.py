"""``physaug augment --config CONFIG``: the whole pipeline (see physaug.pipeline)."""
from __future__ import annotations

import argparse

NAME = "augment"
HELP = "run the whole chain: dataset -> IK + CVAE augmentation -> physics correction -> filters -> export -> report"
DESCRIPTION = (
    "Grow a dataset: load the source clips, generate new motions per class by IK and by the CVAE, correct them "
    "by physics (the sampling corrector by default, PPO on request), keep those that succeed with mean reward "
    ">= 0.7 and that the recogniser assigns to their class, export them in the input's format with a manifest, "
    "and write an HTML report. Resumable: rerun the same command after a kill. Same seed, same dataset. "
    "Example: physaug augment --config configs/hdm05.toml")
ORDER = 5


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", required=True, help="pipeline TOML, or the name of a shipped one (demo: the bundled sample; hdm05: the HDM05 "
                        "protocol), e.g. configs/hdm05.toml or demo")
    p.add_argument("--out", help="output folder (overrides the config's 'out')")
    p.add_argument("--seed", type=int, help="random seed (overrides the config's 'seed')")
    p.add_argument("--ray-address", help="spread the physics correction over this Ray cluster ('auto' or host:port)")
    p.add_argument("--method", choices=("mpc", "ppo"), help="physics corrector (overrides correct.method)")
    p.add_argument("--policy", help="PPO checkpoint for --method ppo")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override any config value, e.g. --set ik.n_per_source=2 (repeatable)")
    p.add_argument("--stop-after", choices=("sources", "ik", "cvae", "correct", "dataset"),
                   help="stop after this stage (a later run resumes)")
    from physaug.commands import add_quiet

    add_quiet(p)
    p.add_argument("--map", metavar="M.toml", help="joint map onto the humanoid (physaug map FILE --map M.toml shows it)")


def run(args: argparse.Namespace) -> int:
    from physaug.errors import ValidationError
    from physaug.io.jointmap import use_joint_map
    from physaug.pipeline import load_config
    from physaug.pipeline import run as run_pipeline

    over: dict[str, object] = {}
    for s in args.set:
        if "=" not in s:
            raise ValidationError(f"--set {s!r}: expected SECTION.KEY=VALUE")
        k, v = s.split("=", 1)
        over[k.strip()] = v.strip()
    for flag, key in ((args.out, "out"), (args.seed, "seed"), (args.ray_address, "correct.ray_address"),
                      (args.method, "correct.method"), (args.policy, "correct.policy")):
        if flag is not None:
            over[key] = flag
    cfg = load_config(args.config, over)
    use_joint_map(args.map)
    _check_learn_extra(cfg)
    ctx = run_pipeline(cfg, progress=not args.quiet, stop_after=args.stop_after)
    st = ctx.stats
    print(f"augment: {len(ctx.sources)} sources, {st.get('ik', {}).get('written', 0)} IK, "
          f"{st.get('cvae', {}).get('written', 0)} CVAE, {st.get('corrected', {}).get('success', 0)}/"
          f"{st.get('corrected', {}).get('total', 0)} corrected successfully, "
          f"{st.get('dataset', {}).get('kept', 0)} kept -> {ctx.out}/dataset")
    if (ctx.out / "report" / "index.html").exists():
        print(f"report: {ctx.out / 'report' / 'index.html'}")
    return 0


def _check_learn_extra(cfg) -> None:
    """The CVAE stage, the recogniser filter and the PPO corrector need torch: say so before anything is written."""
    import importlib.util

    needs = [what for what, on in (("cvae", cfg.cvae.enabled), ("filter.recogniser", cfg.filter.recogniser),
                                   ("correct.method = 'ppo'", cfg.correct.method == "ppo")) if on]
    if needs and importlib.util.find_spec("torch") is None:
        raise ModuleNotFoundError(f"{', '.join(needs)} need torch", name="torch")

