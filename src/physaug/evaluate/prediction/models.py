"""Motion predictors: ``model(obs [B, 12, D]) -> pred [B, 30, D]`` (metres, canonical frame).

* :class:`ResidualGRU` -- Martinez, Black & Romero, "On human motion prediction using
  recurrent neural networks", CVPR 2017: one GRU cell shared by encoder and decoder
  (their ``tied`` seq2seq), a residual connection (``x_{t+1} = x_t + W h_{t+1}``) and
  sampling-based decoding (the decoder always reads its own previous output, in
  training too). The paper's 1024 units are cut to 256 (CPU budget).
* :class:`SiMLPe` -- Guo et al., "Back to MLP: a simple baseline for human motion
  prediction", WACV 2023: DCT over time, a spatial FC, MLP blocks that mix along the
  (DCT) time axis, each ``x + LayerNorm(FC_t(x))``, a spatial FC, inverse DCT and a
  residual with the last observed frame. As 30 predicted > 12 observed frames, the
  input is padded to 42 frames by repeating the last observed frame (the LTD trick,
  Mao et al. 2019) and the last 30 output frames are the prediction.
* :class:`ZeroVelocity` -- repeats the last observed frame (no training; a floor).

Both learned models standardise their inputs with the training windows' per-dimension
mean and std (buffers ``mu``, ``sd``) and predict in those units.
"""
from __future__ import annotations

import numpy as np
import torch
from torch import nn

from physaug.evaluate.prediction.base import _Normalised, dct_matrix  # noqa: F401 (re-exported)
from physaug.evaluate.prediction.data import N_OBS, N_PRED


class ZeroVelocity(_Normalised):
    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return obs[:, -1:].expand(-1, N_PRED, -1).clone()


class ResidualGRU(_Normalised):
    def __init__(self, dim: int, hidden: int = 256, n_pred: int = N_PRED):
        super().__init__(dim)
        self.hidden, self.n_pred = hidden, n_pred
        self.cell = nn.GRUCell(dim, hidden)
        self.out = nn.Linear(hidden, dim)
        with torch.no_grad():  # start near zero velocity (Martinez init the output layer small too)
            self.out.weight.mul_(0.1)
            self.out.bias.zero_()

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        x = (obs - self.mu) / self.sd
        h = x.new_zeros(x.shape[0], self.hidden)
        for t in range(x.shape[1] - 1):
            h = self.cell(x[:, t], h)
        y = x[:, -1]
        outs = []
        for _ in range(self.n_pred):
            h = self.cell(y, h)
            y = y + self.out(h)
            outs.append(y)
        return torch.stack(outs, 1) * self.sd + self.mu


class _TemporalBlock(nn.Module):
    def __init__(self, T: int, dim: int):
        super().__init__()
        self.fc = nn.Linear(T, T)
        self.norm = nn.LayerNorm(dim)
        nn.init.xavier_uniform_(self.fc.weight, gain=1e-8)  # siMLPe: blocks start as the identity
        nn.init.zeros_(self.fc.bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:  # x [B, T, D]
        y = self.fc(x.transpose(1, 2)).transpose(1, 2)
        return x + self.norm(y)


class SiMLPe(_Normalised):
    def __init__(self, dim: int, blocks: int = 8, n_obs: int = N_OBS, n_pred: int = N_PRED):
        super().__init__(dim)
        self.n_obs, self.n_pred = n_obs, n_pred
        T = n_obs + n_pred
        self.register_buffer("D", torch.tensor(dct_matrix(T), dtype=torch.float32))
        self.fc_in = nn.Linear(dim, dim)
        self.blocks = nn.Sequential(*[_TemporalBlock(T, dim) for _ in range(blocks)])
        self.fc_out = nn.Linear(dim, dim)
        nn.init.xavier_uniform_(self.fc_out.weight, gain=1e-8)
        nn.init.zeros_(self.fc_out.bias)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        x = (obs - self.mu) / self.sd
        pad = torch.cat([x, x[:, -1:].expand(-1, self.n_pred, -1)], 1)  # [B, T, D]
        y = torch.einsum("ft,btd->bfd", self.D, pad)
        y = self.fc_out(self.blocks(self.fc_in(y)))
        y = torch.einsum("ft,bfd->btd", self.D, y)
        out = y + x[:, -1:]
        return out[:, self.n_obs:] * self.sd + self.mu


PREDICTORS = {"gru": "residual seq2seq GRU (Martinez 2017)", "mlp": "siMLPe-style DCT + MLP (Guo 2023)",
              "zero": "zero velocity (last observed frame)", "gcn": "LTD-style DCT + graph convolutions (Mao 2019)"}


def make_model(kind: str, dim: int, *, hidden: int = 256, blocks: int = 8) -> nn.Module:
    if kind == "gru":
        return ResidualGRU(dim, hidden)
    if kind == "mlp":
        return SiMLPe(dim, blocks)
    if kind == "zero":
        return ZeroVelocity(dim)
    if kind == "gcn":
        from physaug.evaluate.prediction.gcn import LTDGCN

        return LTDGCN(dim)
    from physaug.errors import ValidationError

    raise ValidationError(f"unknown predictor {kind!r} (choose from {', '.join(PREDICTORS)})")


def n_params(model: nn.Module) -> int:
    return int(sum(p.numel() for p in model.parameters()))


__all__ = ["ResidualGRU", "SiMLPe", "ZeroVelocity", "make_model", "dct_matrix", "PREDICTORS", "n_params"]
