"""Benchmark: physaug's batched PPO against stable-baselines3's PPO on the same batched environment, at equal wall
time.

Both train on one :class:`physaug.physics.ppo.stream.StreamEnv` built the same way (the kick config's
environments, actuation, feed-forward, rates and termination), on the same references (the bundled sample's
kickLFront1Reps takes of actor bd, retargeted with the config's feet), episodes restarting at a random frame of a
clip drawn uniformly. stable-baselines3 sees it through :class:`StreamVecEnv`, a ``VecEnv`` adapter (one batched
``mujoco.rollout`` step for all environments, as physaug's trainer), with ``VecNormalize`` observation
statistics (physaug normalises observations too). Same PPO settings where both have them: steps per iteration,
minibatch, epochs, gamma, lambda, clip, target KL, gradient clip, policy and value networks [256, 256] with ELU,
initial action std 0.1, policy learning rate, one torch thread. Differences that remain: stable-baselines3 has one
learning rate for policy and value (the policy's, 3e-5; physaug's value net uses 3e-4), and its own minibatch,
advantage-normalisation and KL-stop details.

Prints ``name: value`` lines:
  n_envs, n_steps, seconds          the setting
  {physaug,sb3}_env_steps_per_s     environment steps per second of the whole training loop (rollout + update)
  {physaug,sb3}_iterations          PPO iterations done in the budget
  {physaug,sb3}_reward_first        mean per-step reward of the first iteration's rollout (paper reward, sum reading)
  {physaug,sb3}_reward_last         mean per-step reward of the last three iterations' rollouts
  {physaug,sb3}_reward_at_equal_time the last rollout reward reached by the time the slower side stopped gaining
                                    iterations (the smaller of the two runs' last iteration times)
  {physaug,sb3}_sim_warnings        MuJoCo's unstable-simulation resets during training (counted, not printed)
  speed_ratio_physaug_over_sb3      env steps per second, physaug / sb3
Usage: python benchmarks/ppo_sb3.py [--quick] [--seconds S] [--envs N] [--config CFG]
(needs ``pip install 'physaug[bench]'``: stable-baselines3)
"""
from __future__ import annotations

import argparse
import csv
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "data" / "sample" / "hdm05"


def references(hum, feet: str):
    from physaug.io import load_motion
    from physaug.physics.ppo.sources import ClipSource

    files = sorted(SAMPLE.glob("HDM_bd_kickLFront1Reps_*_120.amc"))
    return ClipSource.from_motions(hum, [load_motion(f) for f in files], feet=feet)


def stream_env(hum, refs, cfg):
    """The environment both trainers use (as physaug.physics.ppo.train builds it)."""
    from physaug.physics.ppo.stream import StreamEnv

    env = StreamEnv(hum, refs[0], cfg.n_envs, settings=cfg.env_settings(), nthread=cfg.nthread)
    env.seed(cfg.seed)
    return env


def make_vec_env(hum, refs, cfg):
    """:class:`StreamVecEnv`: a stable-baselines3 ``VecEnv`` over one batched :class:`StreamEnv`."""
    import gymnasium as gym
    from stable_baselines3.common.vec_env import VecEnv

    class StreamVecEnv(VecEnv):
        def __init__(self):
            self.env = stream_env(hum, refs, cfg)
            self.refs = list(refs)
            self.rng = np.random.default_rng(cfg.seed + 1)
            obs = gym.spaces.Box(-np.inf, np.inf, shape=(self.env.obs_dim,), dtype=np.float32)
            act = gym.spaces.Box(-np.pi, np.pi, shape=(self.env.act_dim,), dtype=np.float32)
            super().__init__(cfg.n_envs, obs, act)
            self._actions = None

        def _start(self, idx):
            k = self.rng.integers(0, len(self.refs), size=len(idx))
            self.env.load(idx, [self.refs[i] for i in k], k)
            self.env.reset_idx(idx)

        def reset(self):
            self._start(np.arange(self.num_envs))
            return self.env.obs().astype(np.float32)

        def step_async(self, actions):
            self._actions = np.clip(np.asarray(actions, dtype=np.float64), -np.pi, np.pi)

        def step_wait(self):
            r, term, trunc, _ = self.env.step(self._actions)
            done = term | trunc
            obs = self.env.obs().astype(np.float32)
            infos = [{} for _ in range(self.num_envs)]
            rows = np.flatnonzero(done)
            for i in rows:
                infos[i]["terminal_observation"] = obs[i].copy()
                infos[i]["TimeLimit.truncated"] = bool(trunc[i] and not term[i])
            if len(rows):
                self._start(rows)
                obs = self.env.obs().astype(np.float32)
            return obs, r.astype(np.float32), done, infos

        def close(self):
            self.env.close()

        def get_attr(self, attr_name, indices=None):
            return [getattr(self, attr_name)] * len(self._get_indices(indices))

        def set_attr(self, attr_name, value, indices=None):
            setattr(self, attr_name, value)

        def env_method(self, method_name, *args, indices=None, **kwargs):
            return [getattr(self, method_name)(*args, **kwargs)] * len(self._get_indices(indices))

        def env_is_wrapped(self, wrapper_class, indices=None):
            return [False] * len(self._get_indices(indices))

    return StreamVecEnv()


def run_physaug(hum, src, cfg, seconds: float, out: Path) -> list[dict]:
    """physaug's trainer for ``seconds`` of loop time; its per-iteration rows (``progress.csv``)."""
    from physaug.physics.ppo.train import train

    cfg.max_minutes = seconds / 60.0
    cfg.total_steps, cfg.eval_every, cfg.ckpt_every = 10 ** 12, 10 ** 9, 10 ** 9
    shutil.rmtree(out, ignore_errors=True)
    train(src, out, cfg, resume=False, progress=False, tensorboard=False)
    rows = list(csv.DictReader(open(out / "progress.csv")))
    out = [{"wall_s": float(r["wall_s"]), "env_steps": int(float(r["env_steps"])),
            "reward": float(r["reward_per_step"])} for r in rows]
    out[-1]["sim_warnings"] = int(sum(float(r.get("sim_warnings") or 0) for r in rows))
    return out


def run_sb3(hum, refs, cfg, seconds: float) -> list[dict]:
    """stable-baselines3's PPO on :class:`StreamVecEnv` for ``seconds`` of training wall time; per-iteration rows."""
    import sys

    import torch

    if "cv2" not in sys.modules:  # a stray namespace package named cv2 breaks sb3's optional OpenCV import
        import importlib.util

        if importlib.util.find_spec("cv2") is None or not hasattr(importlib.import_module("cv2"), "ocl"):
            sys.modules["cv2"] = None
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecNormalize

    torch.set_num_threads(max(1, cfg.torch_threads))
    venv = VecNormalize(make_vec_env(hum, refs, cfg), norm_obs=True, norm_reward=False, clip_obs=1e6,
                        gamma=cfg.ppo.gamma)
    p = cfg.ppo
    model = PPO("MlpPolicy", venv, n_steps=cfg.n_steps, batch_size=p.minibatch, n_epochs=p.epochs, gamma=p.gamma,
                gae_lambda=p.lam, clip_range=p.clip, learning_rate=p.lr, ent_coef=p.ent_coef, vf_coef=p.vf_coef,
                max_grad_norm=p.max_grad_norm, target_kl=p.target_kl, seed=cfg.seed, device="cpu", verbose=0,
                policy_kwargs={"net_arch": {"pi": list(cfg.hidden), "vf": list(cfg.hidden)},
                               "activation_fn": torch.nn.ELU, "log_std_init": cfg.init_log_std})
    rows: list[dict] = []

    class Clock(BaseCallback):
        def _on_training_start(self) -> None:
            self.t0 = time.perf_counter()

        def _on_rollout_end(self) -> None:
            rows.append({"wall_s": time.perf_counter() - self.t0, "env_steps": int(self.num_timesteps),
                         "reward": float(np.mean(self.model.rollout_buffer.rewards))})

        def _on_step(self) -> bool:
            return time.perf_counter() - self.t0 < seconds

    from physaug.physics.sim import MujocoWarnings

    with MujocoWarnings() as warns:  # counted, not printed, as physaug's trainer does
        model.learn(10 ** 12, callback=Clock())
    venv.close()
    rows[-1]["sim_warnings"] = warns.count
    # a row's reward is its rollout's; its time is when that rollout ended (the update after it follows)
    return rows


def summary(name: str, rows: list[dict], t_equal: float) -> dict:
    n = rows[-1]["env_steps"] - rows[0]["env_steps"]
    dt = rows[-1]["wall_s"] - rows[0]["wall_s"]
    at = [r["reward"] for r in rows if r["wall_s"] <= t_equal + 1e-9] or [rows[0]["reward"]]
    out = {f"{name}_env_steps_per_s": n / dt if dt > 0 else float("nan"), f"{name}_iterations": len(rows),
           f"{name}_reward_first": rows[0]["reward"], f"{name}_reward_last": float(np.mean([r["reward"] for r in
                                                                                          rows[-3:]])),
           f"{name}_reward_at_equal_time": at[-1], f"{name}_sim_warnings": rows[-1].get("sim_warnings", 0)}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="20 s each, 64 environments")
    ap.add_argument("--seconds", type=float, default=120.0, help="training wall time of each trainer")
    ap.add_argument("--envs", type=int, help="environments (default: the config's)")
    ap.add_argument("--config", type=Path, default=ROOT / "configs" / "ppo" / "hdm05_kick.toml")
    args = ap.parse_args()
    import importlib.util

    if importlib.util.find_spec("stable_baselines3") is None:
        print("sb3: not installed (pip install 'physaug[bench]'); nothing measured")
        return

    from physaug.humanoid import build_humanoid
    from physaug.physics.ppo.train import load_config

    def config():
        cfg = load_config(args.config)
        cfg.torch_threads = 1  # the cores are shared: one update thread for both
        if args.envs or args.quick:
            cfg.n_envs = args.envs or 64
        return cfg

    seconds = 20.0 if args.quick else args.seconds
    cfg = config()
    hum = build_humanoid(None)
    src = references(hum, cfg.actuation.reference_feet)
    print(f"n_envs: {cfg.n_envs}")
    print(f"n_steps: {cfg.n_steps}")
    print(f"seconds: {seconds:g}")
    with tempfile.TemporaryDirectory() as tmp:
        ours = run_physaug(hum, src, config(), seconds, Path(tmp) / "physaug")
    theirs = run_sb3(hum, src.refs, config(), seconds)
    t_equal = min(ours[-1]["wall_s"], theirs[-1]["wall_s"])
    res = {**summary("physaug", ours, t_equal), **summary("sb3", theirs, t_equal)}
    for k, v in res.items():
        print(f"{k}: {v:.4f}" if isinstance(v, float) else f"{k}: {v}")
    print(f"speed_ratio_physaug_over_sb3: {res['physaug_env_steps_per_s'] / res['sb3_env_steps_per_s']:.3f}")


if __name__ == "__main__":
    main()
