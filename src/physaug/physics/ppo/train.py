"""Lean batched PPO for the imitation task: all environments in one :class:`StreamEnv`
(``mujoco.rollout`` on ``nthread`` threads, the per-step maths in batched numpy), the policy
in torch, no subprocesses.

Per iteration: refresh ``refresh`` motions of the pool (new ones from the source), collect
``n_steps`` steps in each of ``n_envs`` environments (every episode that ends is restarted
with a motion drawn from the pool, from a random frame), GAE, ``epochs`` of minibatch PPO,
and, every ``eval_every`` iterations, deterministic tracking of the held-out clips.

Outputs in ``out``: ``ckpt.pt`` (latest, atomic; resume point), ``policy.pt`` (the latest
policy alone), ``best.pt`` (best held-out mean reward), ``reached_<thr>.pt`` (the first
policy to reach the reward threshold on the held-out clips), ``progress.csv`` (one row per
iteration), TensorBoard event files under ``tb/`` (when ``tensorboard`` is installed),
``run.json`` (resolved config and versions).
"""
from __future__ import annotations

import contextlib
import csv
import dataclasses
import json
import logging
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from physaug.errors import ValidationError
from physaug.fields import check_field_types
from physaug.physics.actuation import PPO_ACTUATION, ActuationConfig, split_actuation
from physaug.physics.assist import AssistMeter, AssistSchedule, check_mode, map_residual_force
from physaug.physics.ppo.ppo import PPOConfig, gae, update
from physaug.physics.ppo.stream import EnvSettings
from physaug.physics.rewards import JOINT_READINGS

log = logging.getLogger(__name__)


@dataclass
class TrainConfig:
    n_envs: int = 64
    n_steps: int = 64
    nthread: int = 2
    torch_threads: int = 1  #: threads of the update (the rollout uses one); 2 pays only on an idle machine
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
    warmup_steps: int = 16  #: steps of observation statistics before training (not counted)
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
        return cls(ppo=ppo, actuation=act, **d)


def apply_assist_schedule(env, settings: EnvSettings, schedule: AssistSchedule, frac: float) -> EnvSettings:
    """Set ``env``'s assist scale to the schedule's at ``frac`` of training; the settings with that scale (what a
    policy saved now records: a correction runs with the assist it was trained under last)."""
    s = schedule.scale(frac)
    env.set_assist_scale(s)
    return dataclasses.replace(settings, assist_scale=s)


def load_config(path) -> TrainConfig:
    from physaug.io.tomlfile import read_toml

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


def train(source, out, cfg: TrainConfig, *, eval_refs=None, resume: bool = True, progress: bool = True,
          tensorboard: bool = True, describe: dict | None = None, stop_at_threshold: bool = False) -> dict:
    """Train a policy on motions from ``source`` (see :mod:`physaug.physics.ppo.sources`); returns a summary.

    ``eval_refs``: held-out references tracked every ``cfg.eval_every`` iterations (their mean
    per-step reward is ``eval/mean_reward``). A ``ckpt.pt`` in ``out`` is resumed from.
    """
    import torch
    from tqdm import tqdm

    from physaug.humanoid import build_humanoid
    from physaug.io.atomic import atomic_write
    from physaug.physics.sim import MujocoWarnings
    from physaug.io.manifest import write_run_info
    from physaug.physics.ppo.correct import FORMAT, save_policy, track
    from physaug.physics.ppo.policy import ActorCritic
    from physaug.physics.ppo.sources import MotionPool
    from physaug.physics.ppo.stream import StreamEnv

    want = cfg.actuation.reference_feet
    feet = getattr(source, "feet", want)
    if feet != want:
        raise ValidationError(f"train-policy: the motion source makes {feet!r} references but the config says "
                              f"reference_feet = {want!r} (the policy would be corrected with the other kind)")

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(max(1, cfg.torch_threads))
    torch.manual_seed(cfg.seed)
    hum = build_humanoid(None, height=cfg.height, mass=cfg.mass)
    humanoid_desc = {"height": cfg.height, "mass": cfg.mass, "skeleton": None}
    ck_path = out / "ckpt.pt"
    ck = torch.load(ck_path, map_location="cpu", weights_only=False) if (resume and ck_path.exists()) else None
    if ck is not None:
        budget = (cfg.total_steps, cfg.max_minutes)
        cfg = TrainConfig.from_dict(ck["config"])  # the run's own config wins over the caller's, but for
        cfg.total_steps, cfg.max_minutes = budget  # the budget (steps, minutes of training in total)
        if hasattr(source, "set_state") and ck.get("source_state"):
            source.set_state(ck["source_state"])
    write_run_info(out, {"command": "train-policy", "train": cfg.to_dict(), "source": describe or {},
                         "resumed": ck is not None})

    pool = MotionPool(source, cfg.pool_size, seed=cfg.seed + 1)
    settings = cfg.env_settings()
    env = StreamEnv(hum, pool.refs[0], cfg.n_envs, settings=settings, nthread=cfg.nthread)
    env.seed(cfg.seed)
    ac = ActorCritic(env.obs_dim, env.act_dim, cfg.hidden, init_log_std=cfg.init_log_std)
    opt = torch.optim.Adam([{"params": [*ac.mu.parameters(), ac.log_std], "lr": cfg.ppo.lr},
                            {"params": list(ac.v.parameters()), "lr": cfg.ppo.vf_lr or cfg.ppo.lr}], eps=1e-5)
    gen = torch.Generator().manual_seed(cfg.seed)
    it, steps, elapsed = 0, 0, 0.0
    best = -np.inf
    reached = None
    if ck is not None:
        ac.load_state_dict(ck["state_dict"])
        opt.load_state_dict(ck["optim"])
        gen.set_state(ck["torch_gen"])
        env.rng.bit_generator.state = ck["env_rng"]
        pool.rng.bit_generator.state = ck["pool_rng"]
        it, steps, elapsed = ck["iteration"], ck["env_steps"], ck["elapsed_s"]
        best, reached = ck.get("best", -np.inf), ck.get("reached")
        log.info("resumed %s at iteration %d (%d env steps, %.1f min)", ck_path, it, steps, elapsed / 60)

    def start(idx):
        refs, ids = pool.draw(len(idx))
        env.load(idx, refs, ids)
        env.reset_idx(idx)

    # MuJoCo's unstable-simulation warnings (the warm-up's too) are counted, not printed; the bar, the logger
    # and the environments are closed however the run ends
    with contextlib.ExitStack() as stack:
        warns = stack.enter_context(MujocoWarnings())
        stack.callback(env.close)
        start(np.arange(cfg.n_envs))
        obs = env.obs()
        if ck is None:  # observation statistics from a short warm-up with the initial policy (not trained on)
            with torch.no_grad():
                for _ in range(cfg.warmup_steps):
                    ac.norm.update(obs)
                    a = ac.mu(ac.norm(torch.as_tensor(obs, dtype=torch.float32))).numpy().astype(np.float64)
                    _, term, trunc, _ = env.step(np.clip(a, -np.pi, np.pi))
                    rows = np.flatnonzero(term | trunc)
                    if len(rows):
                        start(rows)
                    obs = env.obs()
        warmup_warnings = warns.count
        T, n, A = cfg.n_steps, cfg.n_envs, env.act_dim
        buf_obs = np.zeros((T, n, env.obs_dim), dtype=np.float32)
        buf_next = np.zeros((T, n, env.obs_dim), dtype=np.float32)
        buf_act = np.zeros((T, n, A), dtype=np.float32)
        buf_logp = np.zeros((T, n), dtype=np.float32)
        buf_val = np.zeros((T, n))
        buf_rew = np.zeros((T, n))
        buf_term = np.zeros((T, n), dtype=bool)
        buf_done = np.zeros((T, n), dtype=bool)
        ep_ret = np.zeros(n)
        ep_len = np.zeros(n, dtype=int)
        logger = _Logger(out, tensorboard)
        stack.callback(logger.close)
        bar = tqdm(total=cfg.total_steps, initial=min(steps, cfg.total_steps), unit="step", desc="train-policy",
                   disable=not progress, smoothing=0.1)
        stack.callback(bar.close)
        meta = {"source": describe or {}, "train": cfg.to_dict()}

        def save_ckpt():
            obj = {"format": FORMAT, "ac_config": ac.config(), "state_dict": ac.state_dict(), "env": settings.to_dict(),
                   "humanoid": humanoid_desc, "meta": {**meta, "iteration": it, "env_steps": steps},
                   "optim": opt.state_dict(), "torch_gen": gen.get_state(), "env_rng": env.rng.bit_generator.state,
                   "pool_rng": pool.rng.bit_generator.state,
                   "source_state": source.state() if hasattr(source, "state") else None,
                   "iteration": it, "env_steps": steps, "elapsed_s": elapsed, "config": cfg.to_dict(), "best": best,
                   "reached": reached}
            atomic_write(ck_path, lambda p: torch.save(obj, p))
            save_policy(out / "policy.pt", ac, settings, humanoid_desc, {**meta, "iteration": it, "env_steps": steps})

        last_row: dict = {}
        schedule, meter = AssistSchedule.parse(cfg.assist_schedule, "PPO config"), AssistMeter()
        while steps < cfg.total_steps and (cfg.max_minutes is None or elapsed < 60 * cfg.max_minutes):
            settings = apply_assist_schedule(env, settings, schedule, steps / max(cfg.total_steps, 1))
            t0 = time.perf_counter()
            warn0 = warns.count
            pool.refresh(cfg.refresh)
            t_gen = time.perf_counter() - t0
            ep_returns, ep_lens, ep_means = [], [], []
            torch.set_num_threads(1)  # the rollout's small forwards: one thread (the physics has the cores)
            for t in range(T):
                x = torch.as_tensor(obs, dtype=torch.float32)
                with torch.no_grad():
                    xn = ac.norm(x)
                    d = ac.dist(xn)
                    a = d.mean + d.stddev * torch.randn(d.mean.shape, generator=gen)
                    buf_logp[t] = d.log_prob(a).sum(-1).numpy()
                    buf_val[t] = ac.value(xn).numpy()
                buf_obs[t] = xn.numpy()
                buf_act[t] = a.numpy()
                r, term, trunc, info = env.step(np.clip(a.numpy().astype(np.float64), -np.pi, np.pi))
                meter.add(env.last_assist)
                done = term | trunc
                nxt = env.obs()
                buf_next[t] = nxt
                buf_rew[t], buf_term[t], buf_done[t] = r, term, done
                ep_ret += r
                ep_len += 1
                if np.any(done):
                    rows = np.flatnonzero(done)
                    ep_returns.extend(ep_ret[rows].tolist())
                    ep_lens.extend(ep_len[rows].tolist())
                    ep_means.extend((ep_ret[rows] / ep_len[rows]).tolist())
                    ep_ret[rows] = 0.0
                    ep_len[rows] = 0
                    start(rows)
                    nxt = env.obs()
                obs = nxt
            t_roll = time.perf_counter() - t0 - t_gen
            torch.set_num_threads(max(1, cfg.torch_threads))  # the update: the physics is idle now
            with torch.no_grad():
                raw_next = torch.as_tensor(buf_next.reshape(T * n, -1))
                nv = ac.value(ac.norm(raw_next)).numpy().reshape(T, n)
            adv, ret = gae(buf_rew, buf_val, nv, buf_term, buf_done, cfg.ppo.gamma, cfg.ppo.lam)
            batch = {"obs_n": torch.as_tensor(buf_obs.reshape(T * n, -1)),
                     "act": torch.as_tensor(buf_act.reshape(T * n, A)),
                     "logp": torch.as_tensor(buf_logp.reshape(-1)),
                     "adv": torch.as_tensor(adv.reshape(-1), dtype=torch.float32),
                     "ret": torch.as_tensor(ret.reshape(-1), dtype=torch.float32)}
            stats = update(ac, opt, batch, cfg.ppo, gen)
            ac.norm.update(raw_next.numpy().astype(np.float64))  # observation statistics, frozen during a rollout
            t_upd = time.perf_counter() - t0 - t_gen - t_roll
            it += 1
            steps += T * n
            dt = time.perf_counter() - t0
            elapsed += dt
            row = {"iteration": it, "env_steps": steps, "wall_s": round(elapsed, 3), "steps_per_s": T * n / dt,
                   "rollout_steps_per_s": T * n / t_roll, "gen_s": t_gen, "rollout_s": t_roll, "update_s": t_upd,
                   "reward_per_step": float(buf_rew.mean()),
                   "episode_mean_reward": float(np.mean(ep_means)) if ep_means else float("nan"),
                   "episode_len": float(np.mean(ep_lens)) if ep_lens else float("nan"),
                   "episodes": len(ep_lens), "falls": int(buf_term.sum()),
                   "motions_made": pool.made, "episodes_per_motion": pool.draws / max(pool.made, 1),
                   "std": float(ac.log_std.detach().exp().mean()), **stats,
                   "assist_scale": settings.assist_scale, **meter.row()}
            row.update({"eval/mean_reward": float("nan"), "eval/success": float("nan"), "eval/mpjpe_mm": float("nan"),
                        "eval/no_fall": float("nan"), "eval/mean_reward_sum": float("nan"),
                        "eval/mean_reward_mean": float("nan"), "eval_s": 0.0})
            if eval_refs and (it % cfg.eval_every == 0):
                te = time.perf_counter()
                res = track(ac, hum, eval_refs, settings, nthread=cfg.nthread, threshold=cfg.threshold)
                mr = float(np.mean([r.mean_reward for r in res]))
                row.update({"eval/mean_reward": mr, "eval/success": float(np.mean([r.success for r in res])),
                            "eval/mpjpe_mm": float(np.mean([r.mpjpe_mm for r in res])),
                            "eval/no_fall": float(np.mean([r.fell_at is None for r in res])),
                            **{f"eval/mean_reward_{j}": float(np.mean([r.readings[j] for r in res]))
                               for j in JOINT_READINGS},
                            "eval_s": time.perf_counter() - te})
                if mr > best:
                    best = mr
                    save_policy(out / "best.pt", ac, settings, humanoid_desc,
                                {**meta, "iteration": it, "env_steps": steps, "eval_mean_reward": mr})
                if reached is None and mr >= cfg.threshold:
                    reached = {"iteration": it, "env_steps": steps, "wall_s": elapsed, "eval_mean_reward": mr}
                    save_policy(out / f"reached_{cfg.threshold:g}.pt", ac, settings, humanoid_desc,
                                {**meta, "iteration": it, "env_steps": steps, "eval_mean_reward": mr})
            row["sim_warnings"] = warns.count - warn0  # MuJoCo's unstable-simulation resets in this iteration
            logger.write(row, steps)
            last_row = row
            bar.update(T * n)
            bar.set_postfix(r=f"{row['reward_per_step']:.3f}", ev=f"{row.get('eval/mean_reward', float('nan')):.3f}",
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
    from physaug.io.atomic import atomic_write_json

    atomic_write_json(out / "summary.json", json.loads(json.dumps(summary, default=float)))
    return summary
