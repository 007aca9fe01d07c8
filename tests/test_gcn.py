"""LTD-style GCN predictor: shapes, the untrained residual (last observed frame, exactly, with all DCT
coefficients), a tiny fit lowers the loss, same seed same weights, and it is chosen by name."""
from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from physaug.evaluate.prediction.gcn import LTDGCN  # noqa: E402
from physaug.evaluate.prediction.models import PREDICTORS, make_model  # noqa: E402


def _waves(n: int, T: int, D: int, seed: int = 0) -> torch.Tensor:
    """Smooth trajectories: per dimension a sine of random frequency, phase and amplitude."""
    rng = np.random.default_rng(seed)
    t = np.arange(T)[None, :, None]
    f = rng.uniform(0.05, 0.2, (n, 1, D))
    ph = rng.uniform(0, 2 * np.pi, (n, 1, D))
    a = rng.uniform(0.5, 1.5, (n, 1, D))
    return torch.tensor(a * np.sin(2 * np.pi * f * t + ph), dtype=torch.float32)


def test_shapes_and_registration():
    m = LTDGCN(9, hidden=16, stages=1, n_obs=12, n_pred=12)
    assert m(torch.randn(5, 12, 9)).shape == (5, 12, 9)
    assert LTDGCN(9, hidden=8, stages=1)(torch.randn(2, 12, 9)).shape == (2, 30, 9)  # the 60 Hz benchmark's 30
    assert "gcn" in PREDICTORS and isinstance(make_model("gcn", 6), LTDGCN)
    with pytest.raises(ValueError):
        LTDGCN(3, dct_n=0)


def test_zero_output_layer_predicts_the_last_observed_frame():
    torch.manual_seed(0)
    m = LTDGCN(6, hidden=8, stages=1, n_obs=12, n_pred=12).eval()
    with torch.no_grad():
        m.gc_out.weight.zero_()
        m.gc_out.bias.zero_()
    x = torch.randn(3, 12, 6)
    np.testing.assert_allclose(m(x).detach().numpy(), x[:, -1:].expand(-1, 12, -1).numpy(), atol=1e-5)


def _fit(seed: int, steps: int = 150) -> tuple[list[float], LTDGCN]:
    torch.manual_seed(seed)
    m = LTDGCN(6, hidden=32, stages=1, n_obs=12, n_pred=12, dropout=0.0)
    opt = torch.optim.Adam(m.parameters(), lr=3e-3)
    data = _waves(256, 24, 6)
    losses = []
    for s in range(steps):
        idx = torch.from_numpy(np.random.default_rng([seed, s]).integers(0, 256, 32))
        w = data[idx]
        loss = (m(w[:, :12]) - w[:, 12:]).pow(2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    return losses, m


def test_tiny_fit_lowers_the_loss_and_is_seeded():
    torch.set_num_threads(1)
    losses, m = _fit(0)
    held = _waves(64, 24, 6, seed=1)
    m.eval()
    with torch.no_grad():
        after = float((m(held[:, :12]) - held[:, 12:]).pow(2).mean())
        last = float((held[:, 11:12].expand(-1, 12, -1) - held[:, 12:]).pow(2).mean())
    assert np.mean(losses[-10:]) < 0.5 * np.mean(losses[:5])
    assert after < 0.5 * last  # better than repeating the last frame on held-out trajectories
    again, m2 = _fit(0)
    assert again == losses
    assert all(torch.equal(a, b) for a, b in zip(m.state_dict().values(), m2.state_dict().values()))
    other, _ = _fit(1)
    assert other != losses
