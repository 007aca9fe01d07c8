"""PPO pieces: generalised advantage estimation and the clipped-surrogate update."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch


def gae(rewards: np.ndarray, values: np.ndarray, next_values: np.ndarray, terminated: np.ndarray,
        done: np.ndarray, gamma: float, lam: float) -> tuple[np.ndarray, np.ndarray]:
    """Advantages and returns ``[T, n]`` (Schulman et al. 2016), vectorised over environments.

    ``values[t]`` is ``V(s_t)``; ``next_values[t]`` is ``V(s_{t+1})`` of the *same* episode
    (for a truncated step, the value of its final observation); ``terminated[t]``: ``s_{t+1}``
    is terminal (no bootstrap); ``done[t]``: the episode ended at step ``t`` (terminated or
    truncated), so the recursion does not run across it.
    """
    T = rewards.shape[0]
    adv = np.zeros_like(rewards, dtype=np.float64)
    last = np.zeros(rewards.shape[1:], dtype=np.float64)
    for t in range(T - 1, -1, -1):
        nonterm = 1.0 - terminated[t].astype(np.float64)
        delta = rewards[t] + gamma * next_values[t] * nonterm - values[t]
        last = delta + gamma * lam * (1.0 - done[t].astype(np.float64)) * last
        adv[t] = last
    return adv, adv + values


@dataclass
class PPOConfig:
    gamma: float = 0.95
    lam: float = 0.95
    clip: float = 0.2
    epochs: int = 4
    minibatch: int = 1024
    lr: float = 2e-4  #: policy (mean and log-std)
    vf_lr: float | None = None  #: value function (default: lr)
    vf_coef: float = 0.5
    ent_coef: float = 0.0
    max_grad_norm: float = 1.0
    target_kl: float | None = 0.05
    norm_adv: bool = True


def update(ac, opt: torch.optim.Optimizer, batch: dict, cfg: PPOConfig, generator: torch.Generator) -> dict:
    """One PPO update on a rollout ``batch`` (flat tensors: obs_n, act, logp, adv, ret, val)."""
    N = batch["obs_n"].shape[0]
    adv = batch["adv"]
    if cfg.norm_adv:
        adv = (adv - adv.mean()) / (adv.std() + 1e-8)
    stats = {"pi_loss": 0.0, "v_loss": 0.0, "entropy": 0.0, "approx_kl": 0.0, "clip_frac": 0.0}
    n = 0
    stop = False
    for _ in range(cfg.epochs):
        perm = torch.randperm(N, generator=generator)
        for s in range(0, N, cfg.minibatch):
            j = perm[s:s + cfg.minibatch]
            d = ac.dist(batch["obs_n"][j])
            logp = d.log_prob(batch["act"][j]).sum(-1)
            ratio = torch.exp(logp - batch["logp"][j])
            a = adv[j]
            pi_loss = -torch.min(ratio * a, torch.clamp(ratio, 1 - cfg.clip, 1 + cfg.clip) * a).mean()
            v = ac.value(batch["obs_n"][j])
            v_loss = 0.5 * ((v - batch["ret"][j]) ** 2).mean()
            ent = d.entropy().sum(-1).mean()
            loss = pi_loss + cfg.vf_coef * v_loss - cfg.ent_coef * ent
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(ac.parameters(), cfg.max_grad_norm)
            opt.step()
            with torch.no_grad():
                lr = logp - batch["logp"][j]
                kl = float(((torch.exp(lr) - 1) - lr).mean())
                stats["pi_loss"] += float(pi_loss)
                stats["v_loss"] += float(v_loss)
                stats["entropy"] += float(ent)
                stats["approx_kl"] += kl
                stats["clip_frac"] += float(((ratio - 1).abs() > cfg.clip).float().mean())
            n += 1
            if cfg.target_kl is not None and kl > 1.5 * cfg.target_kl:
                stop = True
                break
        if stop:
            break
    out = {k: v / max(n, 1) for k, v in stats.items()}
    out["minibatches"] = n
    return out
