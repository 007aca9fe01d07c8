"""PPO for the imitation task: stable-baselines3's PPO on all environments of one :class:`StreamEnv`
(``mujoco.rollout`` on ``nthread`` threads, the per-step maths in batched numpy, no subprocesses), seen through the
``VecEnv`` adapter :class:`~physaug.physics.ppo.vecenv.StreamVecEnv` with ``VecNormalize`` observation statistics
(:mod:`physaug.physics.ppo.sb3`).

Per iteration: set the root assist's scale to the schedule's at the fraction of ``total_steps`` done
(``assist_schedule``, :func:`apply_assist_schedule`; :mod:`physaug.physics.assist`), refresh ``refresh`` motions of
the pool (new ones from the source), collect ``n_steps`` steps in each of ``n_envs`` environments (every episode
that ends is restarted with a motion drawn from the pool, from a random frame), stable-baselines3's GAE and
``epochs`` of minibatch PPO, and, every ``eval_every`` iterations, deterministic tracking of the held-out clips with
the exported policy (:func:`physaug.physics.ppo.correct.track`).

Outputs in ``out``: ``ckpt.pt`` (latest, atomic; resume point), ``policy.pt`` (the latest policy alone), ``best.pt``
(best held-out mean reward), ``reached_<thr>.pt`` (the first policy to reach the reward threshold on the held-out
clips), ``progress.csv`` (one row per iteration; among its columns ``assist_scale`` and the rollout's mean assist
sizes ``assist_force_bw``, ``assist_torque_bwh``), TensorBoard event files under ``tb/`` (when ``tensorboard`` is
installed), ``run.json`` (resolved config and versions), ``summary.json``. Policy files hold the exported
:class:`~physaug.physics.ppo.policy.ActorCritic` (:func:`~physaug.physics.ppo.correct.save_policy`'s format) and
the environment settings with the assist scale of the iteration they were saved in.
"""
from __future__ import annotations

import contextlib
import csv
import dataclasses
import json
import logging
import random
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from physaug.errors import ValidationError
from physaug.fields import check_field_types
from physaug.physics.actuation import PPO_ACTUATION, ActuationConfig, split_actuation
from physaug.physics.assist import AssistSchedule, check_mode, check_pd_rate, map_residual_force
from physaug.physics.ppo.stream import EnvSettings
from physaug.physics.rewards import JOINT_READINGS

log = logging.getLogger(__name__)


@dataclass
class PPOConfig:
    """The PPO update, in stable-baselines3's terms (``PPO(...)``'s argument in brackets)."""

    gamma: float = 0.95  #: discount (gamma)
    lam: float = 0.95  #: GAE lambda (gae_lambda)
    clip: float = 0.2  #: surrogate clip (clip_range)
    epochs: int = 4  #: passes over each rollout (n_epochs)
    minibatch: int = 1024  #: samples per gradient step (batch_size)
    lr: float = 2e-4  #: Adam's rate of the policy: mean network and log-std (learning_rate)
    vf_lr: float | None = None  #: Adam's rate of the value network (default: lr)
    vf_coef: float = 0.5  #: weight of the value loss, the mean squared error (vf_coef)
    ent_coef: float = 0.0  #: weight of the entropy bonus (ent_coef)
    max_grad_norm: float = 1.0  #: gradient clip (max_grad_norm)
    target_kl: float | None = 0.05  #: an epoch loop stops once a minibatch's KL exceeds 1.5x this (target_kl)
    norm_adv: bool = True  #: normalise advantages per minibatch (normalize_advantage)

@dataclass
class TrainConfig:
    n_envs: int = 64
    n_steps: int = 64
    nthread: int = 2
    torch_threads: int = 1  #: torch threads of the update (the rollout's forwards use one); 2 pays only on an idle machine
    #: rates, feed-forward, servo damping cap, goal ramp, reference kind (a TOML config may give its fields flat,
    #: ``sim_hz = 240.0``, or as an ``[actuation]`` table)
    actuation: ActuationConfig = PPO_ACTUATION
    fall_tol: float = 0.5
    drift_tol: float = 0.5
    #: the root assist (EnvSettings.residual): "none", "learned", "pd", "pd_scaled", "pd_refine"; a config's
    #: residual_force = true is "learned"
    residual: str = "none"
    residual_scale: float = 100.0
    residual_coef_max: float = 1.0
    residual_reward_weight: float | None = None  #: None: 0.1 in the PD modes, else 0
    #: the assist's scale over training: "constant", "constant:<s>" or "linear:<start>:<end>" (AssistSchedule)
    assist_schedule: str = "constant"
    #: the reward's joint reading: "sum" (the formula as printed) or "mean" (DeepMimic's normalised joint weights,
    #: the code MotionAug builds on; physaug.physics.rewards). Evaluations report both readings.
    reward_joints: str = "sum"
    hidden: tuple = (256, 256)
    init_log_std: float = -2.3
    pool_size: int = 256
    refresh: int = 16  #: new motions per iteration
    total_steps: int = 10_000_000
    max_minutes: float | None = None
    warmup_steps: int = 16  #: steps of observation statistics (the initial policy's mean action) before training, not counted
    eval_every: int = 5
    ckpt_every: int = 5
    threshold: float = 0.7
    seed: int = 0
    height: float = 1.70
    mass: float = 70.0
    ppo: PPOConfig = field(default_factory=PPOConfig)

    def env_settings(self) -> EnvSettings:
        """The policy's environment (saved in its file)."""
        return EnvSettings(actuation=self.actuation, fall_tol=self.fall_tol, drift_tol=self.drift_tol,
                           residual=self.residual, residual_scale=self.residual_scale,
                           reward_joints=self.reward_joints, residual_coef_max=self.residual_coef_max,
                           residual_reward_weight=self.residual_reward_weight,
                           assist_scale=AssistSchedule.parse(self.assist_schedule, "PPO config").scale(0.0))

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["hidden"] = list(self.hidden)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "TrainConfig":
        d = dict(d)
        ppo_d = d.pop("ppo", {})
        if not isinstance(ppo_d, dict):
            raise ValidationError(f"PPO config: [ppo] must be a table, got {ppo_d!r}")
        bad = set(ppo_d) - {f.name for f in dataclasses.fields(PPOConfig)}
        if bad:
            raise ValidationError(f"PPO config [ppo]: unknown keys {sorted(bad)}")
        check_field_types(PPOConfig, ppo_d, "PPO config [ppo]")
        ppo = PPOConfig(**ppo_d)
        from physaug.physics.knobs import REMOVED_TRAIN, drop_removed

        d = map_residual_force(drop_removed(d, REMOVED_TRAIN, "PPO config"), "PPO config")
        act, d = split_actuation(d, PPO_ACTUATION, "PPO config")
        names = {f.name for f in dataclasses.fields(cls)} - {"actuation"}
        bad = set(d) - names
        if bad:
            raise ValidationError(f"PPO config: unknown keys {sorted(bad)}")
        check_field_types(cls, d, "PPO config")
        if d.get("reward_joints", "sum") not in JOINT_READINGS:
            raise ValidationError(f"PPO config: reward_joints must be one of {JOINT_READINGS}, "
                                  f"got {d['reward_joints']!r}")
        check_mode(d.get("residual", "none"), "PPO config")
        AssistSchedule.parse(d.get("assist_schedule", "constant"), "PPO config: assist_schedule")
        for k in ("hidden",):
            if k in d:
                d[k] = tuple(d[k])
        cfg = cls(ppo=ppo, actuation=act, **d)
        check_pd_rate(cfg.residual, cfg.actuation.sim_hz, "PPO config")
        return cfg


def apply_assist_schedule(env, settings: EnvSettings, schedule: AssistSchedule, frac: float) -> EnvSettings:
    """Set ``env``'s assist scale to the schedule's at ``frac`` of training; the settings with that scale (what a
    policy saved now records: a correction runs with the assist it was trained under last)."""
    s = schedule.scale(frac)
    env.set_assist_scale(s)
    return dataclasses.replace(settings, assist_scale=s)


def load_config(path) -> TrainConfig:
    """A PPO config: a TOML path, or the name of a shipped one (``hdm05_kick_240hz``: ``configs/ppo/``)."""
    from physaug.io.tomlfile import read_toml
    from physaug.resources import find_config

    path = find_config(path, "ppo", "PPO config")
    d = read_toml(path, "PPO config")
    try:
        return TrainConfig.from_dict(d)
    except (ValidationError, TypeError) as e:  # name the file: "PPO config: ..." alone does not say which
        raise ValidationError(f"{path}: {e}") from None


class _Logger:
    def __init__(self, out: Path, tensorboard: bool = True):
        self.csv_path = out / "progress.csv"
        self.tb = None
        if tensorboard:
            try:
                from torch.utils.tensorboard import SummaryWriter

                self.tb = SummaryWriter(str(out / "tb"))
            except ImportError:  # pragma: no cover
                log.warning("tensorboard is not installed: logging to progress.csv only")
        self._fields = None

    def write(self, row: dict, step: int) -> None:
        if self.tb is not None:
            for k, v in row.items():
                if isinstance(v, (int, float)) and k not in ("iteration", "env_steps") and np.isfinite(v):
                    self.tb.add_scalar(k, v, step)
            self.tb.flush()
        new = not self.csv_path.exists()
        if self._fields is None:
            if not new:
                with open(self.csv_path, newline="") as f:
                    self._fields = next(csv.reader(f), None)
            if not self._fields:
                self._fields = list(row)
                new = True
        with open(self.csv_path, "a", newline="") as f:
            w = csv.DictWriter(f, fieldnames=self._fields, extrasaction="ignore")
            if new:
                w.writeheader()
            w.writerow(row)

    def close(self):
        if self.tb is not None:
            self.tb.close()


def _keep_rows_to(csv_path: Path, iteration: int) -> None:
    """Drop the rows of ``progress.csv`` after ``iteration`` (those of a run killed after its last checkpoint: the
    resumed run writes them again)."""
    if not csv_path.exists():
        return
    with open(csv_path, newline="") as f:
        rows = list(csv.reader(f))
    if not rows or "iteration" not in rows[0]:
        return
    j = rows[0].index("iteration")
    keep = [rows[0]] + [r for r in rows[1:] if r and int(float(r[j])) <= iteration]
    if len(keep) < len(rows):
        from physaug.io.atomic import atomic_write

        def write(p):
            with open(p, "w", newline="") as f:
                csv.writer(f).writerows(keep)

        atomic_write(csv_path, write)


def _check_feet(source, cfg: TrainConfig) -> None:
    want = cfg.actuation.reference_feet
    feet = getattr(source, "feet", want)
    if feet != want:
        raise ValidationError(f"train-policy: the motion source makes {feet!r} references but the config says "
                              f"reference_feet = {want!r} (the policy would be corrected with the other kind)")


def _read_checkpoint(path: Path) -> dict:
    """``ckpt.pt`` as a dict; one written by the earlier trainer (its own PPO) is refused by name."""
    import torch

    from physaug.errors import FormatError

    try:
        ck = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as e:
        raise FormatError(str(path), f"not a torch file: {e}") from e
    if not isinstance(ck, dict) or "sb3" not in ck:
        raise FormatError(str(path), "a checkpoint of the earlier trainer (physaug's own PPO), which the "
                                     "stable-baselines3 trainer cannot resume: train afresh (--fresh or resume=False, "
                                     "or another --out); its policy files (policy.pt, best.pt) still correct")
    return ck


def _restore(ck: dict, model, venv, env, pool) -> None:
    """The checkpoint's model (weights, optimiser, counters), observation statistics and generator states."""
    s = ck["sb3"]
    model.policy.load_state_dict(s["policy"])
    model.policy.optimizer.load_state_dict(s["optim"])
    model._n_updates = int(s["n_updates"])
    model.num_timesteps = int(ck["env_steps"])
    rms = s["obs_rms"]
    venv.obs_rms.mean, venv.obs_rms.var = np.array(rms["mean"]), np.array(rms["var"])
    venv.obs_rms.count = float(rms["count"])
    _set_rng_states(ck["rng"])
    env.rng.bit_generator.state = ck["env_rng"]
    pool.rng.bit_generator.state = ck["pool_rng"]


def _warm_up(model, venv, steps: int) -> None:
    """``steps`` steps of the initial policy's mean action through ``venv`` (``VecNormalize`` gathering observation
    statistics); the model's rollouts carry on from where they end."""
    obs = venv.reset()
    starts = np.ones(venv.num_envs, dtype=bool)
    for _ in range(steps):
        a, _ = model.predict(obs, deterministic=True)
        obs, _, done, _ = venv.step(a)
        starts = done.astype(bool)
    model._last_obs, model._last_episode_starts = obs, starts


def _rng_states() -> dict:
    import torch

    return {"torch": torch.get_rng_state(), "numpy": np.random.get_state(), "python": random.getstate()}


def _set_rng_states(s: dict) -> None:
    import torch

    torch.set_rng_state(s["torch"])
    np.random.set_state(s["numpy"])
    random.setstate(s["python"])


def _update_stats(values: dict) -> dict:
    """stable-baselines3's update figures (its logger's ``train/`` values) under the progress.csv names."""
    names = {"pi_loss": "train/policy_gradient_loss", "v_loss": "train/value_loss", "approx_kl": "train/approx_kl",
             "clip_frac": "train/clip_fraction", "explained_variance": "train/explained_variance"}
    out = {k: float(values.get(v, float("nan"))) for k, v in names.items()}
    out["entropy"] = -float(values.get("train/entropy_loss", float("nan")))
    return out


def _eval_row(res) -> dict:
    return {"eval/mean_reward": float(np.mean([r.mean_reward for r in res])),
            "eval/success": float(np.mean([r.success for r in res])),
            "eval/mpjpe_mm": float(np.mean([r.mpjpe_mm for r in res])),
            "eval/no_fall": float(np.mean([r.fell_at is None for r in res])),
            **{f"eval/mean_reward_{j}": float(np.mean([r.readings[j] for r in res])) for j in JOINT_READINGS}}


_NO_EVAL = {"eval/mean_reward": float("nan"), "eval/success": float("nan"), "eval/mpjpe_mm": float("nan"),
            "eval/no_fall": float("nan"), **{f"eval/mean_reward_{j}": float("nan") for j in JOINT_READINGS},
            "eval_s": 0.0}


def train(source, out, cfg: TrainConfig, *, eval_refs=None, resume: bool = True, progress: bool = True,
          tensorboard: bool = True, describe: dict | None = None, stop_at_threshold: bool = False) -> dict:
    """Train a policy on motions from ``source`` (see :mod:`physaug.physics.ppo.sources`); returns a summary.

    ``eval_refs``: held-out references tracked every ``cfg.eval_every`` iterations (their mean per-step reward is
    ``eval/mean_reward``). A ``ckpt.pt`` in ``out`` is resumed from: the run's own config (but for the budget,
    ``total_steps`` and ``max_minutes``), weights, optimiser, observation statistics, generator states and counters;
    its environments restart, so a resumed run is not bit-identical to an uninterrupted one (two resumptions of
    the same checkpoint are). Same seed, same thread counts: the same policy.
    """
    import torch
    from tqdm import tqdm

    _check_feet(source, cfg)
    check_pd_rate(cfg.residual, cfg.actuation.sim_hz, "PPO config")
    from physaug.physics.ppo import sb3 as sb  # stable-baselines3 missing: one line naming the extra (cli)

    from physaug.humanoid import build_humanoid
    from physaug.io.atomic import atomic_write, atomic_write_json
    from physaug.io.manifest import write_run_info
    from physaug.physics.ppo.correct import FORMAT, save_policy, track
    from physaug.physics.ppo.sources import MotionPool
    from physaug.physics.ppo.stream import StreamEnv
    from physaug.physics.ppo.vecenv import StreamVecEnv
    from physaug.physics.sim import MujocoWarnings

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    ck_path = out / "ckpt.pt"
    ck = _read_checkpoint(ck_path) if (resume and ck_path.exists()) else None
    if ck is not None:
        budget = (cfg.total_steps, cfg.max_minutes)
        cfg = TrainConfig.from_dict(ck["config"])  # the run's own config wins over the caller's, but for
        cfg.total_steps, cfg.max_minutes = budget  # the budget (steps, minutes of training in total)
        if hasattr(source, "set_state") and ck.get("source_state"):
            source.set_state(ck["source_state"])
    write_run_info(out, {"command": "train-policy", "trainer": "stable-baselines3 PPO", "train": cfg.to_dict(),
                         "source": describe or {}, "resumed": ck is not None})
    torch.set_num_threads(max(1, cfg.torch_threads))
    hum = build_humanoid(None, height=cfg.height, mass=cfg.mass)
    humanoid_desc = {"height": cfg.height, "mass": cfg.mass, "skeleton": None}
    settings = cfg.env_settings()
    pool = MotionPool(source, cfg.pool_size, seed=cfg.seed + 1)
    env = StreamEnv(hum, pool.refs[0], cfg.n_envs, settings=settings, nthread=cfg.nthread)
    env.seed(cfg.seed)
    venv = sb.normalised(StreamVecEnv(env, pool), cfg.ppo.gamma)
    model = sb.build_model(venv, cfg)
    it, steps, elapsed = 0, 0, 0.0
    best = -np.inf
    reached = None
    if ck is not None:
        _restore(ck, model, venv, env, pool)
        it, steps, elapsed = ck["iteration"], ck["env_steps"], ck["elapsed_s"]
        best, reached = ck.get("best", -np.inf), ck.get("reached")
        log.info("resumed %s at iteration %d (%d env steps, %.1f min)", ck_path, it, steps, elapsed / 60)
        _keep_rows_to(out / "progress.csv", it)
    clock = sb.IterationClock(cfg.torch_threads)
    meta = {"source": describe or {}, "train": cfg.to_dict(), "trainer": "stable-baselines3 PPO"}

    def policy_file(path: Path, **extra) -> None:
        ac = sb.export_actor(model, venv, cfg.hidden)
        save_policy(path, ac, settings, humanoid_desc, {**meta, "iteration": it, "env_steps": steps, **extra})

    def save_ckpt() -> None:
        ac = sb.export_actor(model, venv, cfg.hidden)
        rms = venv.obs_rms
        obj = {"format": FORMAT, "ac_config": ac.config(), "state_dict": ac.state_dict(), "env": settings.to_dict(),
               "humanoid": humanoid_desc, "meta": {**meta, "iteration": it, "env_steps": steps},
               "sb3": {"policy": model.policy.state_dict(), "optim": model.policy.optimizer.state_dict(),
                       "obs_rms": {"mean": rms.mean.copy(), "var": rms.var.copy(), "count": float(rms.count)},
                       "n_updates": int(model._n_updates)},
               "rng": _rng_states(), "env_rng": env.rng.bit_generator.state,
               "pool_rng": pool.rng.bit_generator.state,
               "source_state": source.state() if hasattr(source, "state") else None,
               "iteration": it, "env_steps": steps, "elapsed_s": elapsed, "config": cfg.to_dict(), "best": best,
               "reached": reached}
        atomic_write(ck_path, lambda p: torch.save(obj, p))
        policy_file(out / "policy.pt")

    # MuJoCo's unstable-simulation warnings (the warm-up's too) are counted, not printed; the bar, the logger
    # and the environments are closed however the run ends
    with contextlib.ExitStack() as stack:
        warns = stack.enter_context(MujocoWarnings())
        stack.callback(venv.close)
        if ck is None:  # observation statistics from a short warm-up with the initial policy (not trained on)
            _warm_up(model, venv, cfg.warmup_steps)
        venv.venv.take_stats()
        warmup_warnings = warns.count
        logger = _Logger(out, tensorboard)
        stack.callback(logger.close)
        bar = tqdm(total=cfg.total_steps, initial=min(steps, cfg.total_steps), unit="step", desc="train-policy",
                   disable=not progress, smoothing=0.1)
        stack.callback(bar.close)
        batch = cfg.n_steps * cfg.n_envs
        last_row: dict = {}
        schedule = AssistSchedule.parse(cfg.assist_schedule, "PPO config")
        while steps < cfg.total_steps and (cfg.max_minutes is None or elapsed < 60 * cfg.max_minutes):
            settings = apply_assist_schedule(env, settings, schedule, steps / max(cfg.total_steps, 1))
            t0 = time.perf_counter()
            warn0, upd0 = warns.count, model._n_updates
            pool.refresh(cfg.refresh)
            t_gen = time.perf_counter() - t0
            model.learn(batch, callback=clock, log_interval=None, reset_num_timesteps=False)  # one rollout, one update
            t_roll, t_upd = clock.rollout_s, time.perf_counter() - clock.rollout_end
            roll = venv.venv.take_stats()
            it += 1
            steps = int(model.num_timesteps)
            dt = time.perf_counter() - t0
            elapsed += dt
            row = {"iteration": it, "env_steps": steps, "wall_s": round(elapsed, 3), "steps_per_s": batch / dt,
                   "rollout_steps_per_s": batch / t_roll, "gen_s": t_gen, "rollout_s": t_roll, "update_s": t_upd,
                   "reward_per_step": roll["reward_per_step"], "episode_mean_reward": roll["episode_mean_reward"],
                   "episode_len": roll["episode_len"], "episodes": roll["episodes"], "falls": roll["falls"],
                   "motions_made": pool.made, "episodes_per_motion": pool.draws / max(pool.made, 1),
                   "std": float(model.policy.log_std.detach().exp().mean()),
                   **_update_stats(model.logger.name_to_value), "epochs": model._n_updates - upd0,
                   "assist_scale": settings.assist_scale, "assist_force_bw": roll["assist_force_bw"],
                   "assist_torque_bwh": roll["assist_torque_bwh"], **_NO_EVAL}
            if eval_refs and (it % cfg.eval_every == 0):
                te = time.perf_counter()
                res = track(sb.export_actor(model, venv, cfg.hidden), hum, eval_refs, settings, nthread=cfg.nthread,
                            threshold=cfg.threshold)
                row.update({**_eval_row(res), "eval_s": time.perf_counter() - te})
                mr = row["eval/mean_reward"]
                if mr > best:
                    best = mr
                    policy_file(out / "best.pt", eval_mean_reward=mr)
                if reached is None and mr >= cfg.threshold:
                    reached = {"iteration": it, "env_steps": steps, "wall_s": elapsed, "eval_mean_reward": mr}
                    policy_file(out / f"reached_{cfg.threshold:g}.pt", eval_mean_reward=mr)
            row["sim_warnings"] = warns.count - warn0  # MuJoCo's unstable-simulation resets in this iteration
            logger.write(row, steps)
            last_row = row
            bar.update(batch)
            bar.set_postfix(r=f"{row['reward_per_step']:.3f}", ev=f"{row['eval/mean_reward']:.3f}",
                            sps=f"{row['steps_per_s']:.0f}")
            if it % cfg.ckpt_every == 0:
                save_ckpt()
            if stop_at_threshold and reached is not None:
                break
        save_ckpt()
    if warns.count:
        log.info("MuJoCo warned %d times in this run (each resets one humanoid and ends its episode); last: %s",
                 warns.count, (warns.last or "").strip())
    summary = {"iterations": it, "env_steps": steps, "wall_s": elapsed, "best_eval_mean_reward": best,
               "reached": reached, "last": last_row, "sim_warnings": warns.count,
               "sim_warnings_warmup": warmup_warnings}  # this run's total; the warm-up's share is in no iteration row
    atomic_write_json(out / "summary.json", json.loads(json.dumps(summary, default=float)))
    return summary
