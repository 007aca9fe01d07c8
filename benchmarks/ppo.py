"""Benchmark: PPO training throughput (physaug's trainer: stable-baselines3's PPO on one batched StreamEnv) and a
kick policy.

Prints ``name: value`` lines:
  physics_only_env_steps_per_s the ceiling: the config's humanoids (n_envs), 4 substeps, mujoco.rollout on
                               2 threads, no numpy/policy (physics_only_sim_warnings: MuJoCo's
                               unstable-simulation resets in it; training runs log theirs per iteration
                               in progress.csv, sim_warnings)
  train_env_steps_per_s        the trainer (physaug.physics.ppo.train), whole training loop (motion
                               generation + rollout + update), 2 physics threads, the kick config's envs
  rollout_env_steps_per_s      the same run, the rollout phase alone
  sb3_train_env_steps_per_s    stable-baselines3's PPO (its defaults, [256, 256]) on a SubprocVecEnv of 2
                               ImitationEnv (--sb3): one mj_step loop and pipe per environment against the
                               trainer's one batched mujoco.rollout
  hours_to_reward_0_7          from a training run (--run DIR, made by `physaug train-policy`, or
                               trained here for --minutes): wall time until the held-out mean
                               per-step reward first reached 0.7 ("not reached" otherwise), in the
                               run's reward_joints reading; _sum_reading / _mean_reading: the same
                               evaluations in each reading (physaug.physics.rewards: the sum over joints
                               as printed, or DeepMimic's normalised joint weights, the code MotionAug
                               builds on); hours_to_mean_reading_0_7_no_fall:
                               until the mean reading reached 0.7 with every held-out clip tracked to
                               its end (MotionAug keeps a clip only then)
  best_heldout_mean_reward     best held-out mean per-step reward of that run, and when (hours)
  heldout_success_rate         of the reached-0.7 policy (else the best one) on the held-out takes
                               (no fall and >= 0.7; _sum_reading / _mean_reading: in each reading)
  heldout_mpjpe_mm             idem
Held out: HDM05 actor tr's kickLFront1Reps takes; training: IK kicks from the bd, bk, dg, mm takes
with configs/ik/hdm05_kickLFront1Reps.toml (``--source ik``, the paper's; ``--spec`` another spec), or kicks
sampled from a CVAE trained on those actors (``--source cvae --cvae MODEL``, e.g. ``physaug train-cvae ...
--heldout tr``).

--compare [POLICY ...] corrects, clip by clip, the held-out actor tr's 5 kicks and the 10 IK kicks made from them
(benchmarks/correct.py's IK set, heldout_ik_kicks) with each policy (a shipped name such as hdm05_kick, or a
policy file; default hdm05_kick), at the assist its file records and no other, and with the sampling corrector
(defaults, clip i seeded i), and prints per corrector (``ppo``, ``ppo2``, ... in the order given, and ``mpc``) and
set (kicks, ik_kicks, all): kept_up (clips tracked to their end without failing: the corrector's success, the same
criteria for both), g_mpjpe_cm, skate_mm_in / _out, skate_ratio_in / _out, jerk_ratio, the judge's figures
(``../shared/tools/judge.py`` reading the written files, its own readers, the source's rate, world frame) of every
clip with an output, residual_force_bw_mean / _max and residual_torque_bwh_mean (the assist: |F| / (m g),
|tau| / (m g h)), realtime_factor and physics_steps_per_s (this process, 2 rollout threads); one line per clip.
Usage: python benchmarks/ppo.py [--quick] [--sb3] [--no-throughput] [--run DIR | --minutes 60]
                                [--source ik|cvae --cvae MODEL] [--spec SPEC]
       python benchmarks/ppo.py --compare [POLICY ...] [--no-mpc]
"""
from __future__ import annotations

import argparse
import glob
import json
import math
import re
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
from physaug.io.datasets import shared_data_dir  # noqa: E402

DATA = shared_data_dir() / "hdm05"
KICKS = DATA / "cut" / "kickLFront1Reps"


def _load(f):
    from physaug.io import load_motion

    a = re.search(r"HDM_(\w\w)_", str(f)).group(1)
    return load_motion(f, skeleton=DATA / "asf" / f"HDM_{a}.asf")


def _takes(cls: str) -> list[str]:
    return sorted(glob.glob(str(DATA / "cut" / cls / "HDM_*.amc")))


def kick_sets():
    files = _takes(KICKS.name)
    train = [_load(f) for f in files if "HDM_tr_" not in f]
    held = [_load(f) for f in files if "HDM_tr_" in f]
    return train, held


class _EnvFactory:
    def __init__(self, hum, refs, seed):
        self.hum, self.refs, self.seed = hum, refs, seed

    def __call__(self):
        from stable_baselines3.common.monitor import Monitor

        from physaug.physics.env import ImitationEnv

        env = Monitor(ImitationEnv(self.hum, self.refs, sim_hz=120.0))
        env.reset(seed=self.seed)
        return env


def sb3_rate(hum, refs, steps: int) -> float:
    import torch

    import physaug.physics.ppo.vecenv  # noqa: F401 - first: it guards stable-baselines3's optional OpenCV import
    from stable_baselines3 import PPO
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import SubprocVecEnv

    torch.set_num_threads(1)
    venv = SubprocVecEnv([_EnvFactory(hum, refs, k) for k in range(2)], start_method="fork")
    model = PPO("MlpPolicy", venv, n_steps=512, batch_size=256, n_epochs=4, seed=0, verbose=0,
                policy_kwargs={"net_arch": [256, 256]}, device="cpu")
    model.learn(1024)  # warm-up (process start, first update)
    t = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    dt = time.perf_counter() - t
    venv.close()
    return steps / dt


def loop_rates(progress_csv: Path) -> dict:
    """Throughput of a training run from its ``progress.csv``, the first (warm-up) iteration left
    out, held-out evaluation excluded: env steps per second of the loop (generation + rollout +
    update) and of the rollout, and the update's and generation's shares."""
    import csv

    rows = list(csv.DictReader(open(progress_csv)))
    body = rows[1:]
    roll = sum(float(r["rollout_s"]) for r in body)
    upd = sum(float(r["update_s"]) for r in body)
    gen = sum(float(r["gen_s"]) for r in body)
    n = float(rows[-1]["env_steps"]) - float(rows[0]["env_steps"])
    tot = roll + upd + gen
    return {"train_env_steps_per_s": n / tot, "rollout_env_steps_per_s": n / roll, "update_share": upd / tot,
            "motion_generation_share": gen / tot, "env_steps": int(float(rows[-1]["env_steps"])), "rows": rows}


def zero_action(ac):
    """A copy of actor-critic ``ac`` whose mean action is exactly 0 (its output layer zeroed)."""
    import copy

    import torch

    zero = copy.deepcopy(ac)
    with torch.no_grad():
        last = [m for m in zero.mu.modules() if isinstance(m, torch.nn.Linear)][-1]
        last.weight.zero_()
        last.bias.zero_()
    return zero


def report_run(run: Path, held_refs_for, hum) -> None:
    """Print the run's figures; ``held_refs_for(feet)``: the held-out references retargeted with the policy's
    ``reference_feet`` mode."""
    import csv

    from physaug.physics.ppo.correct import load_policy, track

    rows = list(csv.DictReader(open(run / "progress.csv")))

    def curve(col):
        return [(float(r["wall_s"]), float(r[col])) for r in rows if r.get(col) not in ("", "nan", None)
                and not math.isnan(float(r[col]))]

    def hours_to(col, name):
        c = curve(col)
        if not c:
            print(f"{name}: not logged by this run")
            return
        hit = next((w for w, m in c if m >= 0.7), None)
        print(f"{name}: {hit / 3600:.3f}" if hit is not None else
              f"{name}: not reached in {float(rows[-1]['wall_s']) / 3600:.3f} h")

    ev = curve("eval/mean_reward")
    info = json.loads((run / "run.json").read_text()).get("config", {}).get("train", {})
    print(f"run_reward_joints: {info.get('reward_joints', 'sum')}")
    # the run's own reading (what it trains on), then each reading of the same evaluations (older runs lack them)
    hours_to("eval/mean_reward", "hours_to_reward_0_7")
    hours_to("eval/mean_reward_sum", "hours_to_reward_0_7_sum_reading")
    hours_to("eval/mean_reward_mean", "hours_to_reward_0_7_mean_reading")
    nf = [(float(r["wall_s"]), float(r["eval/mean_reward_mean"]), float(r["eval/no_fall"])) for r in rows
          if r.get("eval/no_fall") not in ("", "nan", None) and not math.isnan(float(r["eval/no_fall"]))]
    hit = next((w for w, m, f in nf if m >= 0.7 and f == 1.0), None)
    if nf:  # MotionAug keeps a clip only if it runs to the end with a mean reward over 0.7: every held-out clip
        print(f"hours_to_mean_reading_0_7_no_fall: {hit / 3600:.3f}" if hit is not None else
              f"hours_to_mean_reading_0_7_no_fall: not reached in {float(rows[-1]['wall_s']) / 3600:.3f} h")
    if ev:
        w, m = max(ev, key=lambda x: x[1])
        print(f"best_heldout_mean_reward: {m:.4f}")
        print(f"best_heldout_at_hours: {w / 3600:.3f}")
    print(f"run_env_steps: {rows[-1]['env_steps']}")
    print(f"run_train_env_steps_per_s: {float(rows[-1]['env_steps']) / float(rows[-1]['wall_s']):.0f}")
    pol = run / "reached_0.7.pt"
    if not pol.exists():
        pol = run / "best.pt"
    b = load_policy(pol)
    held_refs = held_refs_for(b.env.actuation.reference_feet)
    res = track(b.ac, hum, held_refs, b.env)
    print(f"heldout_policy: {pol.name}")
    print(f"heldout_mean_reward: {np.mean([r.mean_reward for r in res]):.4f}")
    for j in ("sum", "mean"):
        print(f"heldout_mean_reward_{j}_reading: {np.mean([r.readings[j] for r in res]):.4f}")
        print(f"heldout_success_rate_{j}_reading: "
              f"{np.mean([r.fell_at is None and r.readings[j] >= 0.7 for r in res]):.3f}")
    print(f"heldout_success_rate: {np.mean([r.success for r in res]):.3f}")
    print(f"heldout_mpjpe_mm: {np.mean([r.mpjpe_mm for r in res]):.1f}")
    print(f"heldout_completed_without_fall: {np.mean([r.fell_at is None for r in res]):.3f}")
    for k in ("pose", "vel", "com"):  # the reward's factors (eqs. 15-17), mean over steps and clips
        print(f"heldout_{k}_factor: {np.mean([r.terms[k] for r in res]):.4f}")
    # the same references with zero action (the PD targets, plus the feed-forward if the policy has it)
    z = track(zero_action(b.ac), hum, held_refs, b.env)
    print(f"heldout_zero_action_mean_reward: {np.mean([r.mean_reward for r in z]):.4f}")
    for j in ("sum", "mean"):
        print(f"heldout_zero_action_mean_reward_{j}_reading: {np.mean([r.readings[j] for r in z]):.4f}")
    for k in ("pose", "vel", "com"):
        print(f"heldout_zero_action_{k}_factor: {np.mean([r.terms[k] for r in z]):.4f}")


def compare(policies, mpc: bool = True) -> None:
    """The ``--compare`` figures (module doc): every policy and the sampling corrector on the held-out sets."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import correct as cb  # benchmarks/correct.py: the IK set and the judge's reading of the written files

    from physaug.correction import correct_motion
    from physaug.correction.runner import load_input
    from physaug.physics.ppo.correct import load_policy

    sets = {"kicks": [load_input(f) for f in _takes(KICKS.name) if "HDM_tr_" in f],
            "ik_kicks": cb.heldout_ik_kicks()}
    judge = cb._judge_module()
    runs = [(f"ppo{k + 1 if k else ''}", load_policy(p)) for k, p in enumerate(policies)]
    if mpc:
        runs.append(("mpc", None))
    for label, bundle in runs:
        if bundle is not None:
            env = bundle.env
            print(f"{label}_policy: {bundle.path}")
            print(f"{label}_assist: {env.residual} at scale {env.assist_scale:g}")
        per = {}
        for name, motions in sets.items():
            rows, judged = [], []
            for i, m in enumerate(motions):
                c = (correct_motion(m, seed=i) if bundle is None else
                     correct_motion(m, method="ppo", policy=bundle, seed=i))
                r = c.row
                rows.append(r)
                if judge is not None:
                    judged.append(cb._judged(judge, m, c.motion))
                j = judged[-1] if judged else {}
                print(f"  {label} {name}[{i}] {Path(str(m.source)).name}: kept_up={r['success']} "
                      f"failed_s={None if r['failed_frame'] is None else round(r['failed_frame'] / r['fps'], 2)} "
                      f"g_mpjpe_cm={100 * r['g_mpjpe_m']:.1f} skate={r['before']['skate_mm_per_frame']:.2f}->"
                      f"{r['after']['skate_mm_per_frame']:.2f} jerk_ratio={r['jerk_ratio']:.2f} "
                      f"judge_g_mpjpe_cm={j.get('g_mpjpe_cm', float('nan')):.1f} "
                      f"assist_bw={r['residual_force_bw_mean']:.3f} rtf={r['realtime_factor']:.2f}", flush=True)
            per[name] = (rows, judged)
        per["all"] = tuple(sum((per[n][k] for n in sets), []) for k in (0, 1))
        for name, (rows, judged) in per.items():
            p = f"{label}_{name}"
            print(f"{p}_kept_up: {sum(r['success'] for r in rows)} of {len(rows)}")
            print(f"{p}_kept_up_rate: {np.mean([r['success'] for r in rows]):.3f}")
            print(f"{p}_g_mpjpe_cm: {100 * np.mean([r['g_mpjpe_m'] for r in rows]):.2f}")
            for k, side in (("skate_mm_per_frame", "skate_mm"), ("skate_ratio", "skate_ratio")):
                print(f"{p}_{side}_in: {np.mean([r['before'][k] for r in rows]):.3f}")
                print(f"{p}_{side}_out: {np.mean([r['after'][k] for r in rows]):.3f}")
            print(f"{p}_jerk_ratio: {np.mean([r['jerk_ratio'] for r in rows]):.2f}")
            for key in (judged[0] if judged else {}):
                print(f"{p}_judge_{key}: {np.mean([d[key] for d in judged]):.3f}")
            print(f"{p}_residual_force_bw_mean: {np.mean([r['residual_force_bw_mean'] for r in rows]):.4f}")
            print(f"{p}_residual_force_bw_max: {max(r['residual_force_bw_max'] for r in rows):.4f}")
            print(f"{p}_residual_torque_bwh_mean: {np.mean([r['residual_torque_bwh_mean'] for r in rows]):.4f}")
            dur = sum(cb._corrected_s(r) for r in rows)
            wall = sum(r["wall_s"] for r in rows)
            print(f"{p}_realtime_factor: {dur / max(wall, 1e-9):.2f}")
            print(f"{p}_physics_steps_per_s: {sum(r['physics_steps'] for r in rows) / max(wall, 1e-9):.0f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--compare", nargs="*", metavar="POLICY",
                    help="correct the held-out kicks and IK kicks with these policies (default hdm05_kick) and the "
                         "sampling corrector, clip by clip (module doc)")
    ap.add_argument("--no-mpc", action="store_true", help="--compare: leave the sampling corrector out")
    ap.add_argument("--quick", action="store_true", help="short throughput runs, no kick training")
    ap.add_argument("--torch-threads", type=int, help="torch threads of the update (default: the config's)")
    ap.add_argument("--sb3", action="store_true", help="also measure PPO on subprocess environments")
    ap.add_argument("--run", type=Path, help="report a finished train-policy run instead of training")
    ap.add_argument("--minutes", type=float, default=60.0, help="training budget for the kick policy")
    ap.add_argument("--config", type=Path, default=ROOT / "configs" / "ppo" / "hdm05_kick.toml",
                    help="PPO config of the throughput and kick runs (default configs/ppo/hdm05_kick.toml)")
    ap.add_argument("--out", type=Path, default=Path("/tmp/physaug_ppo_bench"))
    ap.add_argument("--source", choices=["ik", "cvae"], default="ik", help="motion source of the kick training")
    ap.add_argument("--cvae", type=Path, help="trained CVAE model.pt with class kickLFront1Reps (--source cvae)")
    ap.add_argument("--no-throughput", action="store_true", help="skip the throughput runs")
    ap.add_argument("--spec", type=Path, default=ROOT / "configs" / "ik" / "hdm05_kickLFront1Reps.toml",
                    help="IK spec of the kick source (default: the paper's, configs/ik/hdm05_kickLFront1Reps.toml)")
    args = ap.parse_args()
    if args.compare is not None:
        compare(args.compare or ["hdm05_kick"], mpc=not args.no_mpc)
        return
    if args.source == "cvae" and args.run is None and args.cvae is None:
        ap.error("--source cvae needs --cvae MODEL")

    from physaug.augment.ik import load_spec
    from physaug.errors import ValidationError

    try:  # before the takes are loaded: a bad spec is one usage error
        spec = load_spec(args.spec)
    except ValidationError as e:
        ap.error(str(e))
    from physaug.humanoid import build_humanoid
    from physaug.physics.ppo.sources import ClipSource, CVAESource, IKSource
    from physaug.physics.ppo.train import load_config, train

    train_m, held_m = kick_sets()
    hum = build_humanoid(None)
    feet = load_config(args.config).actuation.reference_feet
    held = ClipSource.from_motions(hum, held_m, feet=feet).refs

    if not args.no_throughput:
        throughput(args, hum, held, train_m, spec)
    if args.quick:
        return
    run = args.run
    if run is None:
        run = args.out / f"kick_{args.source}"
        kcfg = load_config(args.config)
        kcfg.max_minutes = args.minutes
        if args.source == "cvae":
            src = CVAESource(hum, args.cvae, "kickLFront1Reps", fps=kcfg.actuation.control_hz, seed=kcfg.seed,
                             feet=kcfg.actuation.reference_feet)
        else:
            src = IKSource(hum, train_m, spec, seed=kcfg.seed, feet=kcfg.actuation.reference_feet)
        print(f"kick_source: {args.source}")
        if args.source == "ik":
            print(f"kick_spec: {args.spec}")
        train(src, run, kcfg, eval_refs=held, progress=False, describe=src.describe())
    report_run(run, lambda f: ClipSource.from_motions(hum, held_m, feet=f).refs, hum)


def throughput(args, hum, held, train_m, spec) -> None:
    """The physics-only ceiling, the trainer's loop rate and (``--sb3``) PPO on subprocess environments."""
    from physaug.physics.ppo.sources import IKSource
    from physaug.physics.ppo.train import load_config, train

    # the ceiling: physics alone (the config's humanoids, 4 substeps, one mujoco.rollout per control step,
    # 2 threads)
    from physaug.physics.ppo.stream import StreamEnv

    ne = load_config(args.config).n_envs
    env = StreamEnv(hum, held[0], ne, nthread=2)
    env.load(np.arange(ne), [held[i % len(held)] for i in range(ne)])
    env.reset_idx(np.arange(ne))
    from physaug.physics.env import pd_targets

    ctrl = pd_targets(env.ref_qpos[np.arange(ne), env.frame], np.zeros((ne, 45)))
    reps = 20 if args.quick else 60
    from physaug.physics.sim import MujocoWarnings

    with MujocoWarnings() as warns:  # counted, not printed (humanoids that fall and blow up are reset by MuJoCo)
        t = time.perf_counter()
        for _ in range(reps):
            env.sim.step(ctrl, env.nsub)
        dt = time.perf_counter() - t
    print(f"physics_only_env_steps_per_s: {ne * reps / dt:.0f}")
    print(f"physics_only_sim_warnings: {warns.count}")
    print(f"n_envs: {ne}")
    env.close()

    # throughput of the trainer (a fresh short run)
    cfg = load_config(args.config)  # the kick run's settings
    steps = (8 if args.quick else 32) * cfg.n_envs * cfg.n_steps  # iterations of the config's batch
    cfg.total_steps, cfg.eval_every, cfg.ckpt_every, cfg.nthread = steps, 10 ** 9, 10 ** 9, 2
    if args.torch_threads:
        cfg.torch_threads = args.torch_threads
    print(f"torch_threads: {cfg.torch_threads}")
    src = IKSource(hum, train_m, spec, seed=0, feet=cfg.actuation.reference_feet)
    out = args.out / "throughput"
    import shutil

    shutil.rmtree(out, ignore_errors=True)
    train(src, out, cfg, resume=False, progress=False, tensorboard=False)
    rate = loop_rates(out / "progress.csv")
    for k in ("train_env_steps_per_s", "rollout_env_steps_per_s"):
        print(f"{k}: {rate[k]:.0f}")
    for k in ("update_share", "motion_generation_share"):
        print(f"{k}: {rate[k]:.3f}")
    if args.sb3:
        print(f"sb3_train_env_steps_per_s: {sb3_rate(hum, held, 2048 if args.quick else 8192):.0f}")


if __name__ == "__main__":
    main()
