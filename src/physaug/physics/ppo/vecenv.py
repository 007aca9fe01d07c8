"""The batched imitation environment as a stable-baselines3 ``VecEnv``.

:class:`StreamVecEnv` steps all environments of one :class:`~physaug.physics.ppo.stream.StreamEnv` together (one
``mujoco.rollout`` call per step, no subprocesses). Every episode that ends is restarted in its slot with a motion
drawn from a :class:`~physaug.physics.ppo.sources.MotionPool`, from a random frame (the environment's
``random_start``). Observations are the environment's 237 numbers (float32), actions are clipped to ``[-pi, pi]``.
An episode that ends at its clip's last frame is a truncation (``TimeLimit.truncated``: stable-baselines3 bootstraps
it from the value of its final observation), a fall or drift a termination. Each step's root assist sizes
(``env.last_assist``, :mod:`physaug.physics.assist`) go into an :class:`~physaug.physics.assist.AssistMeter`, whose
means :meth:`StreamVecEnv.take_stats` returns.

Importing this module imports stable-baselines3 (the ``learn`` extra).
"""
from __future__ import annotations

import sys
from typing import Any, Sequence

import numpy as np

from physaug.physics.assist import AssistMeter


def _guard_cv2() -> None:
    """A stray namespace package named ``cv2`` (one without OpenCV's ``ocl``) breaks stable-baselines3's optional
    OpenCV import: treat it as absent."""
    if "cv2" in sys.modules:
        return
    import importlib
    import importlib.util

    try:
        found = importlib.util.find_spec("cv2") is not None
        if found and not hasattr(importlib.import_module("cv2"), "ocl"):
            sys.modules["cv2"] = None  # type: ignore[assignment]
    except ImportError:
        sys.modules["cv2"] = None  # type: ignore[assignment]


_guard_cv2()

import gymnasium as gym  # noqa: E402
from stable_baselines3.common.vec_env import VecEnv  # noqa: E402


class StreamVecEnv(VecEnv):
    """``env``'s ``n`` humanoids as a ``VecEnv``; episodes restart with motions drawn from ``pool``.

    :meth:`take_stats` returns the rollout's figures since its last call (steps, reward, finished episodes, falls,
    the mean root assist).
    """

    def __init__(self, env, pool):
        self.env, self.pool = env, pool
        obs = gym.spaces.Box(-np.inf, np.inf, shape=(env.obs_dim,), dtype=np.float32)
        act = gym.spaces.Box(-np.pi, np.pi, shape=(env.act_dim,), dtype=np.float32)
        self.render_mode = None
        super().__init__(env.n, obs, act)
        self._actions: np.ndarray | None = None
        self._ep_ret = np.zeros(env.n)
        self._ep_len = np.zeros(env.n, dtype=int)
        self._assist = AssistMeter()
        self._clear_stats()

    def _clear_stats(self) -> None:
        self._steps, self._reward, self._falls = 0, 0.0, 0
        self._returns: list[float] = []
        self._lens: list[int] = []
        self._assist.row()  # its means and a reset

    def take_stats(self) -> dict:
        """Since the last call: ``steps`` (env steps), ``reward_per_step``, ``episodes`` finished, their mean
        ``episode_len`` and ``episode_mean_reward`` (return / length), ``falls`` (terminations), the root assist's
        mean sizes per step ``assist_force_bw`` (``|F| / (m g)``) and ``assist_torque_bwh`` (``|tau| / (m g h)``; 0
        without an assist)."""
        lens, rets = np.asarray(self._lens, dtype=float), np.asarray(self._returns)
        out = {**self._assist.row(), "steps": self._steps, "reward_per_step": self._reward / max(self._steps, 1),
               "episode_mean_reward": float(np.mean(rets / lens)) if len(lens) else float("nan"),
               "episode_len": float(lens.mean()) if len(lens) else float("nan"), "episodes": len(lens),
               "falls": self._falls}
        self._clear_stats()
        return out

    def start(self, idx: np.ndarray) -> None:
        """New episodes in slots ``idx``: a motion each from the pool, from a random frame."""
        refs, ids = self.pool.draw(len(idx))
        self.env.load(idx, refs, ids)
        self.env.reset_idx(idx)
        self._ep_ret[idx] = 0.0
        self._ep_len[idx] = 0

    def reset(self) -> np.ndarray:
        self.start(np.arange(self.num_envs))
        return self.env.obs().astype(np.float32)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.clip(np.asarray(actions, dtype=np.float64), -np.pi, np.pi)

    def step_wait(self):
        r, term, trunc, _ = self.env.step(self._actions)
        self._assist.add(self.env.last_assist)
        done = term | trunc
        obs = self.env.obs().astype(np.float32)
        self._ep_ret += r
        self._ep_len += 1
        self._steps += self.num_envs
        self._reward += float(r.sum())
        self._falls += int(term.sum())
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        rows = np.flatnonzero(done)
        for i in rows:
            infos[i]["terminal_observation"] = obs[i].copy()
            infos[i]["TimeLimit.truncated"] = bool(trunc[i] and not term[i])
        if len(rows):
            self._returns.extend(self._ep_ret[rows].tolist())
            self._lens.extend(self._ep_len[rows].tolist())
            self.start(rows)
            obs = self.env.obs().astype(np.float32)
        return obs, r.astype(np.float32), done, infos

    def close(self) -> None:
        self.env.close()

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """The environment's own generator is seeded by its owner (:meth:`StreamEnv.seed`); nothing here."""
        return [None] * self.num_envs

    def get_attr(self, attr_name: str, indices=None) -> list:
        return [getattr(self, attr_name)] * len(self._get_indices(indices))

    def set_attr(self, attr_name: str, value, indices=None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *args, indices=None, **kwargs) -> list:
        return [getattr(self, method_name)(*args, **kwargs)] * len(self._get_indices(indices))

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False] * len(self._get_indices(indices))
