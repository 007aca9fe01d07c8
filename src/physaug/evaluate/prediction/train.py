"""Training and scoring of one predictor: seeded, deterministic, early-stopped on validation MPJPE."""
from __future__ import annotations

import copy
import time
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from physaug.errors import ValidationError
from physaug.evaluate.prediction.data import N_OBS, N_PRED, WindowSet


@dataclass(frozen=True)
class TrainConfig:
    """Budget and hyper-parameters (same for every training set, so the comparison is fair:
    a fixed number of optimiser steps, whatever the set's size)."""

    steps: int = 1500  #: maximum optimiser steps
    batch: int = 64
    lr: float = 1e-3  #: Adam; cosine decay to lr * lr_final over ``steps``
    lr_final: float = 0.05
    weight_decay: float = 0.0
    clip: float = 1.0  #: gradient-norm clip
    eval_every: int = 100  #: validation every this many steps
    patience: int = 5  #: stop after this many validations without improvement
    gru_hidden: int = 256
    mlp_blocks: int = 8
    threads: int = 1
    noise_frac: float = 0.01  #: noise set: std = noise_frac * per-dimension std of the training data
    noise_on: str = "inputs"  #: "inputs" (observed frames only) or "sequence" (observed and target)
    real_fraction: float | None = None  #: None: sample the union uniformly; else this share of each batch is real
    stats_max: int = 20000  #: windows used for the normalisation statistics

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @staticmethod
    def quick() -> "TrainConfig":
        return TrainConfig(steps=60, batch=32, eval_every=20, patience=3, gru_hidden=64, mlp_blocks=2, threads=1)


def mpjpe(pred: np.ndarray, target: np.ndarray) -> np.ndarray:
    """``[N, H]`` mean per-joint position error in millimetres of ``[N, H, J*3]`` arrays in metres."""
    pred = np.asarray(pred, dtype=np.float64)
    target = np.asarray(target, dtype=np.float64)
    d = (pred - target).reshape(pred.shape[:-1] + (-1, 3))
    return np.linalg.norm(d, axis=-1).mean(-1) * 1000.0


def predict(model, windows: np.ndarray, batch: int = 1024) -> np.ndarray:
    """``[N, 30, D]`` predictions for ``windows [N, 42, D]`` (only the first 12 frames are read)."""
    import torch

    model.eval()
    outs = []
    with torch.no_grad():
        for s in range(0, len(windows), batch):
            x = torch.as_tensor(windows[s:s + batch, :N_OBS], dtype=torch.float32)
            outs.append(model(x).numpy())
    return np.concatenate(outs) if outs else np.zeros((0, N_PRED, windows.shape[-1]), np.float32)


def evaluate(model, windows: np.ndarray) -> np.ndarray:
    """``[30]`` MPJPE (mm) per predicted frame, averaged over ``windows [N, 42, D]``."""
    if len(windows) == 0:
        raise ValidationError("evaluate: no windows")
    return mpjpe(predict(model, windows), windows[:, N_OBS:]).mean(0)


def data_stats(train: WindowSet, max_windows: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-dimension mean and std (floored at 1 cm) over the frames of the training windows.
    Over at most ``max_windows`` windows, evenly spaced (deterministic, seed-independent)."""
    n = len(train)
    idx = np.arange(n) if n <= max_windows else np.linspace(0, n - 1, max_windows).round().astype(int)
    w = train.get(idx, np.float64)
    flat = w.reshape(-1, w.shape[-1])
    return flat.mean(0), np.maximum(flat.std(0), 1e-2)


def add_noise(w: np.ndarray, sd: np.ndarray, rng: np.random.Generator, on: str = "inputs") -> np.ndarray:
    """``w [B, 42, D]`` plus Gaussian noise of per-dimension std ``sd [D]``, on the observed frames
    only (``on="inputs"``) or on all frames (``"sequence"``)."""
    if on not in ("inputs", "sequence"):
        raise ValidationError(f"noise_on must be 'inputs' or 'sequence', got {on!r}")
    n = rng.standard_normal(w.shape).astype(w.dtype) * np.asarray(sd, dtype=w.dtype)
    if on == "inputs":
        n[:, N_OBS:] = 0.0
    return w + n


def train_predictor(kind: str, train: WindowSet, val: np.ndarray, cfg: TrainConfig, seed: int, *,
                    noise: bool = False, progress: bool = False, desc: str = "") -> tuple[Any, dict[str, Any]]:
    """Train predictor ``kind`` on ``train`` windows; returns ``(best model, log)``.

    ``val`` are validation windows ``[N, 42, D]`` (real takes of the training actors);
    the returned model is the one with the lowest mean validation MPJPE. With ``noise``,
    each drawn window gets fresh Gaussian noise of std ``cfg.noise_frac`` times the
    per-dimension std of the training data on its observed frames (``noise_on="inputs"``)
    or on all 42 frames (``"sequence"``)."""
    import torch
    from tqdm import tqdm

    from physaug.evaluate.prediction.models import make_model, n_params

    if len(train) == 0:
        raise ValidationError("train_predictor: no training windows")
    torch.set_num_threads(max(1, int(cfg.threads)))
    torch.manual_seed(seed)
    rng = np.random.default_rng([seed, 7919])
    D = train.n_joints * 3
    train.materialize()
    mu, sd = data_stats(train, cfg.stats_max)
    model = make_model(kind, D, hidden=cfg.gru_hidden, blocks=cfg.mlp_blocks)
    model.set_stats(mu, sd)
    t0 = time.perf_counter()
    log: dict[str, Any] = {"kind": kind, "seed": seed, "params": n_params(model), "train_windows": len(train),
                           "real_windows": int(train.is_real.sum()), "val_windows": int(len(val)), "history": []}
    if kind == "zero":
        log.update(best_step=0, steps=0, seconds=0.0, best_val=float(evaluate(model, val).mean()))
        return model, log
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    sched = torch.optim.lr_scheduler.LambdaLR(
        opt, lambda s: cfg.lr_final + (1 - cfg.lr_final) * 0.5 * (1 + np.cos(np.pi * min(s, cfg.steps) / cfg.steps)))
    noise_sd = (cfg.noise_frac * sd).astype(np.float32) if noise else None
    real_idx = np.flatnonzero(train.is_real)
    aug_idx = np.flatnonzero(~train.is_real)
    mix = cfg.real_fraction is not None and len(aug_idx) > 0 and len(real_idx) > 0
    best, best_state, best_step, bad = np.inf, copy.deepcopy(model.state_dict()), 0, 0
    bar = tqdm(range(1, cfg.steps + 1), desc=desc or kind, disable=not progress, unit="step", leave=False)
    step = 0
    for step in bar:
        model.train()
        if mix:
            nr = int(round(cfg.batch * float(cfg.real_fraction)))
            idx = np.concatenate([real_idx[rng.integers(0, len(real_idx), nr)],
                                  aug_idx[rng.integers(0, len(aug_idx), cfg.batch - nr)]])
        else:
            idx = rng.integers(0, len(train), cfg.batch)
        w = train.get(idx)
        if noise_sd is not None:
            w = add_noise(w, noise_sd, rng, cfg.noise_on)
        x = torch.from_numpy(w)
        pred = model(x[:, :N_OBS])
        loss = (pred - x[:, N_OBS:]).reshape(pred.shape[0], N_PRED, -1, 3).norm(dim=-1).mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        if cfg.clip:
            torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.clip)
        opt.step()
        sched.step()
        if step % cfg.eval_every == 0 or step == cfg.steps:
            v = float(evaluate(model, val).mean())
            log["history"].append({"step": step, "train_loss_mm": float(loss.item()) * 1000, "val_mm": v})
            bar.set_postfix(val=f"{v:.1f}")
            if v < best - 1e-6:
                best, best_state, best_step, bad = v, copy.deepcopy(model.state_dict()), step, 0
            else:
                bad += 1
                if bad >= cfg.patience:
                    break
    model.load_state_dict(best_state)
    log.update(best_step=best_step, steps=step, seconds=round(time.perf_counter() - t0, 3), best_val=best)
    return model, log
