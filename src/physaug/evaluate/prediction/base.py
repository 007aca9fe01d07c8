"""Pieces the predictors share: input standardisation and the DCT matrix."""
from __future__ import annotations

import numpy as np
import torch
from torch import nn


class _Normalised(nn.Module):
    def __init__(self, dim: int):
        super().__init__()
        self.register_buffer("mu", torch.zeros(dim))
        self.register_buffer("sd", torch.ones(dim))

    def set_stats(self, mu: np.ndarray, sd: np.ndarray) -> None:
        self.mu.copy_(torch.as_tensor(mu, dtype=self.mu.dtype))
        self.sd.copy_(torch.as_tensor(sd, dtype=self.sd.dtype))



def dct_matrix(n: int) -> np.ndarray:
    """Orthonormal DCT-II matrix ``[n, n]`` (rows = frequencies): ``X = D x``, ``x = D^T X``."""
    k = np.arange(n)[:, None]
    i = np.arange(n)[None, :]
    D = np.sqrt(2.0 / n) * np.cos(np.pi * (2 * i + 1) * k / (2 * n))
    D[0] /= np.sqrt(2.0)
    return D
