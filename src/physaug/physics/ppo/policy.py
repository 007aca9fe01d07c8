"""The network a policy file holds: Gaussian MLP policy, value function and running observation normalisation
(torch). The trainer exports stable-baselines3's model into it (:func:`physaug.physics.ppo.sb3.export_actor`); the
corrector runs it (:func:`physaug.physics.ppo.correct.track`)."""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np
import torch
from torch import nn


class RunningNorm(nn.Module):
    """Running mean / variance of observations (parallel Welford), applied as ``clip((x - mu) / sd)``."""

    def __init__(self, dim: int, clip: float = 5.0, eps: float = 1e-4):
        super().__init__()
        self.register_buffer("mean", torch.zeros(dim, dtype=torch.float64))
        self.register_buffer("var", torch.ones(dim, dtype=torch.float64))
        self.register_buffer("count", torch.tensor(eps, dtype=torch.float64))
        self.clip = float(clip)

    @torch.no_grad()
    def update(self, x: np.ndarray | torch.Tensor) -> None:
        x = torch.as_tensor(x, dtype=torch.float64).reshape(-1, self.mean.shape[0])
        bm, bv, bn = x.mean(0), x.var(0, unbiased=False), x.shape[0]
        d = bm - self.mean
        tot = self.count + bn
        self.mean += d * bn / tot
        m2 = self.var * self.count + bv * bn + d * d * self.count * bn / tot
        self.var.copy_(m2 / tot)
        self.count.copy_(tot)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        sd = torch.sqrt(self.var + 1e-8).to(x.dtype)
        return torch.clamp((x - self.mean.to(x.dtype)) / sd, -self.clip, self.clip)


def mlp(sizes: Sequence[int], act=nn.ELU, out_gain: float = 1.0) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        lin = nn.Linear(sizes[i], sizes[i + 1])
        last = i == len(sizes) - 2
        nn.init.orthogonal_(lin.weight, out_gain if last else math.sqrt(2))
        nn.init.zeros_(lin.bias)
        layers.append(lin)
        if not last:
            layers.append(act())
    return nn.Sequential(*layers)


class ActorCritic(nn.Module):
    """``pi(a|s) = N(mu(s), diag(exp(log_std)^2))`` with a state-independent ``log_std``; ``V(s)``.

    Both networks read the normalised observation; they share nothing else.
    """

    def __init__(self, obs_dim: int, act_dim: int, hidden: Sequence[int] = (256, 256), init_log_std: float = -1.6,
                 obs_clip: float = 5.0):
        super().__init__()
        self.obs_dim, self.act_dim, self.hidden = int(obs_dim), int(act_dim), tuple(int(h) for h in hidden)
        self.norm = RunningNorm(obs_dim, clip=obs_clip)
        self.mu = mlp([obs_dim, *self.hidden, act_dim], out_gain=0.01)
        self.v = mlp([obs_dim, *self.hidden, 1], out_gain=1.0)
        self.log_std = nn.Parameter(torch.full((act_dim,), float(init_log_std)))

    def config(self) -> dict:
        return {"obs_dim": self.obs_dim, "act_dim": self.act_dim, "hidden": list(self.hidden),
                "obs_clip": self.norm.clip}

    def dist(self, obs_n: torch.Tensor) -> torch.distributions.Normal:
        return torch.distributions.Normal(self.mu(obs_n), self.log_std.exp().expand(obs_n.shape[0], -1))

    def value(self, obs_n: torch.Tensor) -> torch.Tensor:
        return self.v(obs_n).squeeze(-1)

    @torch.no_grad()
    def act(self, obs: np.ndarray, deterministic: bool = False, generator: torch.Generator | None = None):
        """Actions, log-probs and values (numpy) for raw observations ``obs [n, obs_dim]``."""
        x = self.norm(torch.as_tensor(obs, dtype=torch.float32))
        mu = self.mu(x)
        v = self.value(x)
        if deterministic:
            a = mu
        else:
            std = self.log_std.exp()
            a = mu + std * torch.randn(mu.shape, generator=generator)
        logp = torch.distributions.Normal(mu, self.log_std.exp()).log_prob(a).sum(-1)
        return a.numpy().astype(np.float64), logp.numpy(), v.numpy()
