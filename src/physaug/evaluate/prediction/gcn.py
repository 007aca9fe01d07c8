"""LTD-style graph-convolutional predictor (Mao, Liu, Salzmann & Li, "Learning trajectory dependencies for
human motion prediction", ICCV 2019), the model MotionAug reports most.

``model(obs [B, n_obs, D]) -> pred [B, n_pred, D]``. Each of the ``D = 3 J`` coordinate trajectories is padded
to ``n_obs + n_pred`` frames by repeating the last observed frame, and encoded by its first ``dct_n`` DCT
coefficients; the ``D`` trajectories are the nodes of a fully connected graph whose adjacency is learnt. A
graph convolution is ``H' = A H W + b`` (``A [D, D]``, ``W [F, F']``); the network is one graph convolution
to ``hidden`` features, ``stages`` residual blocks of two graph convolutions (batch norm, tanh, dropout), and
one back to ``dct_n`` coefficients, plus the input coefficients (a residual: the untrained network predicts
the last observed frame). The inverse DCT gives the trajectories; the last ``n_pred`` frames are the
prediction. Inputs are standardised with the training windows' per-dimension mean and std (``set_stats``).
LTD's 12 stages of 256 features are cut to ``stages`` (2) and ``hidden`` (128) for CPU budgets.
"""
from __future__ import annotations

import math

import torch
from torch import nn

from physaug.evaluate.prediction.data import N_OBS, N_PRED
from physaug.evaluate.prediction.base import _Normalised, dct_matrix


class GraphConv(nn.Module):
    """``H' = A H W + b`` on ``H [B, nodes, F_in]`` with a learnt dense adjacency ``A [nodes, nodes]``."""

    def __init__(self, f_in: int, f_out: int, nodes: int):
        super().__init__()
        s = 1.0 / math.sqrt(f_out)
        self.weight = nn.Parameter(torch.empty(f_in, f_out).uniform_(-s, s))
        self.adj = nn.Parameter(torch.empty(nodes, nodes).uniform_(-s, s))
        self.bias = nn.Parameter(torch.empty(f_out).uniform_(-s, s))

    def forward(self, h: torch.Tensor) -> torch.Tensor:
        return torch.matmul(self.adj, torch.matmul(h, self.weight)) + self.bias


class _Block(nn.Module):
    """Two graph convolutions with batch norm, tanh and dropout, and a residual connection."""

    def __init__(self, f: int, nodes: int, dropout: float):
        super().__init__()
        self.gc1, self.gc2 = GraphConv(f, f, nodes), GraphConv(f, f, nodes)
        self.bn1, self.bn2 = nn.BatchNorm1d(nodes * f), nn.BatchNorm1d(nodes * f)
        self.drop = nn.Dropout(dropout)

    def _step(self, gc, bn, h):
        y = gc(h)
        B, n, f = y.shape
        return self.drop(torch.tanh(bn(y.reshape(B, -1)).reshape(B, n, f)))

    def forward(self, h: torch.Tensor) -> torch.Tensor:
        return h + self._step(self.gc2, self.bn2, self._step(self.gc1, self.bn1, h))


class LTDGCN(_Normalised):
    def __init__(self, dim: int, hidden: int = 128, stages: int = 2, dct_n: int | None = None, dropout: float = 0.1,
                 n_obs: int = N_OBS, n_pred: int = N_PRED):
        super().__init__(dim)
        self.n_obs, self.n_pred = n_obs, n_pred
        T = n_obs + n_pred
        self.dct_n = T if dct_n is None else int(dct_n)
        if not 1 <= self.dct_n <= T:
            raise ValueError(f"dct_n must be in [1, {T}], got {dct_n}")
        D = dct_matrix(T)
        self.register_buffer("dct", torch.tensor(D[:self.dct_n], dtype=torch.float32))  # [K, T]
        self.register_buffer("idct", torch.tensor(D[:self.dct_n].T, dtype=torch.float32))  # [T, K]
        self.gc_in = GraphConv(self.dct_n, hidden, dim)
        self.bn_in = nn.BatchNorm1d(dim * hidden)
        self.blocks = nn.Sequential(*[_Block(hidden, dim, dropout) for _ in range(stages)])
        self.gc_out = GraphConv(hidden, self.dct_n, dim)
        self.drop = nn.Dropout(dropout)
        with torch.no_grad():  # start near the residual (the last observed frame), as the other predictors do
            self.gc_out.weight.mul_(0.1)
            self.gc_out.bias.zero_()

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        x = (obs - self.mu) / self.sd
        pad = torch.cat([x, x[:, -1:].expand(-1, self.n_pred, -1)], 1)  # [B, T, D]
        c = torch.einsum("kt,btd->bdk", self.dct, pad)  # [B, D, K]
        h = self.gc_in(c)
        B, n, f = h.shape
        h = self.drop(torch.tanh(self.bn_in(h.reshape(B, -1)).reshape(B, n, f)))
        y = self.gc_out(self.blocks(h)) + c
        out = torch.einsum("tk,bdk->btd", self.idct, y)
        return out[:, self.n_obs:] * self.sd + self.mu


__all__ = ["GraphConv", "LTDGCN"]
