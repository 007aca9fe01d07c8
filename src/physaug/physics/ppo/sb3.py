"""stable-baselines3's PPO for the imitation task: the model the trainer builds, and its export to the project's
policy file.

:func:`build_model` makes ``PPO("MlpPolicy")`` on a :class:`~physaug.physics.ppo.vecenv.StreamVecEnv` wrapped in
``VecNormalize`` (observations only: running mean and variance, ``clip((x - mean) / sqrt(var + 1e-8), -5, 5)``).
The networks are the project's: separate policy and value MLPs (``hidden``, ELU, orthogonal initialisation, output
gains 0.01 and 1), a state-independent log-std starting at ``init_log_std``. The value net may learn at its own rate
(``vf_lr``): the policy's optimiser holds two parameter groups.

:func:`export_actor` copies the model and the normaliser's statistics into an
:class:`~physaug.physics.ppo.policy.ActorCritic`, the network a policy file holds and the corrector runs: its mean
action is the model's deterministic action on the same observation (tested).

Importing this module imports stable-baselines3 (the ``learn`` extra).
"""
from __future__ import annotations

import time

import numpy as np
import torch

from physaug.physics.ppo.vecenv import StreamVecEnv  # noqa: F401  (first: it guards stable-baselines3's import)
from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.callbacks import BaseCallback  # noqa: E402
from stable_baselines3.common.logger import Logger  # noqa: E402
from stable_baselines3.common.policies import ActorCriticPolicy  # noqa: E402
from stable_baselines3.common.vec_env import VecNormalize  # noqa: E402

OBS_CLIP = 5.0


class TwoRatePolicy(ActorCriticPolicy):
    """``ActorCriticPolicy`` whose Adam keeps the value parameters in their own group, at ``vf_lr_scale`` times the
    policy's rate (:class:`TwoRatePPO` applies the scale whenever stable-baselines3 sets the rate)."""

    def __init__(self, *args, vf_lr_scale: float = 1.0, **kwargs):
        self.vf_lr_scale = float(vf_lr_scale)
        super().__init__(*args, **kwargs)

    def _build(self, lr_schedule) -> None:
        super()._build(lr_schedule)
        vf = [*self.mlp_extractor.value_net.parameters(), *self.value_net.parameters()]
        ids = {id(p) for p in vf}
        pi = [p for p in self.parameters() if id(p) not in ids]
        lr = lr_schedule(1)
        self.optimizer = self.optimizer_class([{"params": pi, "lr": lr, "lr_scale": 1.0},
                                               {"params": vf, "lr": lr * self.vf_lr_scale,
                                                "lr_scale": self.vf_lr_scale}], lr=lr, **self.optimizer_kwargs)


class TwoRatePPO(PPO):
    """``PPO`` that keeps :class:`TwoRatePolicy`'s value group at its own rate."""

    def _update_learning_rate(self, optimizers) -> None:
        super()._update_learning_rate(optimizers)
        for opt in optimizers if isinstance(optimizers, list) else [optimizers]:
            for g in opt.param_groups:
                g["lr"] *= g.get("lr_scale", 1.0)


def normalised(venv: StreamVecEnv, gamma: float) -> VecNormalize:
    """``venv`` behind ``VecNormalize`` (observations only; rewards as the environment gives them)."""
    return VecNormalize(venv, norm_obs=True, norm_reward=False, clip_obs=OBS_CLIP, gamma=gamma)


def build_model(venv: VecNormalize, cfg) -> TwoRatePPO:
    """The PPO model for ``cfg`` (:class:`~physaug.physics.ppo.train.TrainConfig`) on ``venv``, seeded by
    ``cfg.seed`` (stable-baselines3 seeds Python's, numpy's and torch's global generators)."""
    p = cfg.ppo
    hidden = [int(h) for h in cfg.hidden]
    kw = {"net_arch": {"pi": hidden, "vf": hidden}, "activation_fn": torch.nn.ELU, "log_std_init": cfg.init_log_std,
          "ortho_init": True, "vf_lr_scale": (p.vf_lr / p.lr) if p.vf_lr else 1.0}
    model = TwoRatePPO(TwoRatePolicy, venv, n_steps=cfg.n_steps, batch_size=p.minibatch, n_epochs=p.epochs,
                      gamma=p.gamma, gae_lambda=p.lam, clip_range=p.clip, learning_rate=p.lr, ent_coef=p.ent_coef,
                      vf_coef=p.vf_coef, max_grad_norm=p.max_grad_norm, target_kl=p.target_kl,
                      normalize_advantage=p.norm_adv, seed=cfg.seed, device="cpu", verbose=0, policy_kwargs=kw)
    model.set_logger(Logger(folder=None, output_formats=[]))  # the update's figures stay in memory (name_to_value)
    return model


class IterationClock(BaseCallback):
    """Times each rollout (``rollout_s``; ``rollout_end``: when it ended, the update starts) and sets torch's
    threads: one for the rollout's small forwards (the physics has the cores), ``update_threads`` for the update."""

    def __init__(self, update_threads: int = 1):
        super().__init__(verbose=0)
        self.update_threads = max(1, int(update_threads))
        self.rollout_s = self.rollout_end = self._t0 = 0.0

    def _on_rollout_start(self) -> None:
        torch.set_num_threads(1)
        self._t0 = time.perf_counter()

    def _on_rollout_end(self) -> None:
        self.rollout_end = time.perf_counter()
        self.rollout_s = self.rollout_end - self._t0
        torch.set_num_threads(self.update_threads)

    def _on_step(self) -> bool:
        return True


def export_actor(model: PPO, venv: VecNormalize, hidden):
    """An :class:`ActorCritic` with ``model``'s networks and ``venv``'s observation statistics (torch's global
    generator left as it was: exporting, to evaluate or save, does not change the training)."""
    from physaug.physics.ppo.policy import ActorCritic

    pol = model.policy
    with torch.random.fork_rng(devices=[]):  # its initialisation must not move the generator the training samples from
        ac = ActorCritic(venv.observation_space.shape[0], venv.action_space.shape[0], hidden, obs_clip=venv.clip_obs)
    lin = [m for m in pol.mlp_extractor.policy_net if isinstance(m, torch.nn.Linear)] + [pol.action_net]
    vlin = [m for m in pol.mlp_extractor.value_net if isinstance(m, torch.nn.Linear)] + [pol.value_net]
    ours = [m for m in ac.mu if isinstance(m, torch.nn.Linear)]
    vours = [m for m in ac.v if isinstance(m, torch.nn.Linear)]
    if len(lin) != len(ours) or len(vlin) != len(vours):
        raise ValueError(f"export_actor: the model's layers do not match hidden={list(hidden)}")
    rms = venv.obs_rms
    with torch.no_grad():
        for a, b in (*zip(ours, lin), *zip(vours, vlin)):
            a.weight.copy_(b.weight)
            a.bias.copy_(b.bias)
        ac.log_std.copy_(pol.log_std)
        ac.norm.mean.copy_(torch.as_tensor(np.asarray(rms.mean, dtype=np.float64)))
        ac.norm.var.copy_(torch.as_tensor(np.asarray(rms.var, dtype=np.float64)))
        ac.norm.count.fill_(float(rms.count))
    ac.eval()
    return ac
