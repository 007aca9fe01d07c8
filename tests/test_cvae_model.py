"""CVAE networks and loss terms (checked on hand-made inputs), and a tiny training run:
outputs, determinism, resume after a kill, sampling onto a skeleton."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from physaug.augment.cvae import model as M  # noqa: E402


def test_recon_loss_by_hand():
    x = torch.zeros(2, 3, 4)
    x_hat = torch.zeros(2, 3, 4)
    x_hat[0, 0, 0] = 2.0
    x_hat[1, 2, 3] = -1.0
    assert float(M.recon_loss(x, x_hat)) == pytest.approx((4.0 + 1.0) / 24)


def test_kl_and_prior_loss_by_hand():
    mu = torch.zeros(2, 5)
    logvar = torch.zeros(2, 5)
    assert torch.allclose(M.kl_divergence(mu, logvar), torch.zeros(2))
    mu[0] = 1.0  # KL = 0.5 * mu^2 per dim
    logvar[1, 0] = math.log(2.0)  # 0.5 * (2 - 1 - log 2)
    kl = M.kl_divergence(mu, logvar)
    assert kl[0].item() == pytest.approx(2.5)
    assert kl[1].item() == pytest.approx(0.5 * (1 - math.log(2.0)))
    assert M.prior_loss(mu, logvar, 10).item() == pytest.approx((2.5 + 0.5 * (1 - math.log(2.0))) / 2 / 10)
    # against the closed form of a Gaussian KL by numerical integration in 1-D
    m, s = 0.7, 0.6
    xs = np.linspace(-8, 8, 200001)
    q = np.exp(-(xs - m) ** 2 / (2 * s * s)) / (s * np.sqrt(2 * np.pi))
    p = np.exp(-xs ** 2 / 2) / np.sqrt(2 * np.pi)
    num = np.trapezoid(q * np.log(q / p), xs)
    assert M.kl_divergence(torch.tensor([[m]]), torch.tensor([[2 * math.log(s)]])).item() == pytest.approx(num, rel=1e-6)


def test_gan_terms_by_hand():
    zero = torch.zeros(4)
    # D = 1/2 everywhere: value = 2 log(1/2)
    assert M.gan_value(zero, zero).item() == pytest.approx(2 * math.log(0.5))
    assert M.discriminator_loss(zero, zero).item() == pytest.approx(-2 * math.log(0.5))
    assert M.generator_adv_loss(zero, "minimax").item() == pytest.approx(math.log(0.5))
    assert M.generator_adv_loss(zero, "nonsaturating").item() == pytest.approx(-math.log(0.5))
    # explicit probabilities: D(real) = 0.9, D(fake) = 0.2
    lr_, lf = math.log(0.9 / 0.1), math.log(0.2 / 0.8)
    real, fake = torch.full((3,), lr_), torch.full((5,), lf)
    assert M.gan_value(real, fake).item() == pytest.approx(math.log(0.9) + math.log(0.8))
    assert M.generator_adv_loss(fake, "minimax").item() == pytest.approx(math.log(0.8))
    assert M.generator_adv_loss(fake, "nonsaturating").item() == pytest.approx(-math.log(0.2))
    # a confident, right discriminator has (nearly) zero loss; stable at large logits
    assert M.discriminator_loss(torch.full((2,), 50.0), torch.full((2,), -50.0)).item() < 1e-12
    assert math.isfinite(M.gan_value(torch.full((2,), -200.0), torch.full((2,), 200.0)).item())
    with pytest.raises(ValueError):
        M.generator_adv_loss(fake, "wasserstein")


def test_mismatch_loss_by_hand():
    """Real windows shown with a wrong class are fakes: the discriminator minimises -log(1 - D)."""
    assert M.mismatch_loss(torch.zeros(3)).item() == pytest.approx(-math.log(0.5))
    assert M.mismatch_loss(torch.full((2,), math.log(0.2 / 0.8))).item() == pytest.approx(-math.log(0.8))
    assert M.mismatch_loss(torch.full((2,), -50.0)).item() < 1e-12  # a wrong class told apart: no loss


def test_minimax_gradient_pushes_fakes_up():
    """Minimising log(1 - D(fake)) raises the fake logit (the generator fools D)."""
    logit = torch.tensor([0.3], requires_grad=True)
    M.generator_adv_loss(logit, "minimax").backward()
    assert logit.grad.item() < 0
    assert logit.grad.item() == pytest.approx(-torch.sigmoid(torch.tensor(0.3)).item())


def test_feature_matching_by_hand():
    real = torch.tensor([[1.0, 0.0], [3.0, 2.0]])  # mean (2, 1)
    fake = torch.tensor([[0.0, 0.0], [0.0, 4.0]], requires_grad=True)  # mean (0, 2)
    loss = M.feature_matching_loss(real, fake)
    assert loss.item() == pytest.approx(4.0 + 1.0)
    loss.backward()
    # d/d fake_ij of sum_j (r_j - mean_i f_ij)^2 = -2 (r_j - m_j) / n: each fake row moves towards the real mean
    assert torch.allclose(fake.grad, torch.tensor([[-2.0, 1.0], [-2.0, 1.0]]))
    # frames of a frame discriminator are pooled with the batch: [B, T, H] as [B*T, H]
    r3, f3 = torch.randn(2, 3, 4), torch.randn(2, 3, 4)
    assert M.feature_matching_loss(r3, f3).item() == pytest.approx(
        float(torch.sum((r3.mean((0, 1)) - f3.mean((0, 1))) ** 2)), rel=1e-6)
    assert M.feature_matching_loss(r3, r3.clone()).item() == 0.0


def test_discriminator_features_feed_their_heads():
    torch.manual_seed(0)
    d = M.Discriminators(5, 3, 8)
    x, c = torch.randn(2, 7, 5), torch.eye(3)[[0, 2]]
    assert d.seq.features(x, c).shape == (2, 8) and d.frame.features(x, c).shape == (2, 7, 8)
    assert torch.allclose(d.seq.head(d.seq.features(x, c))[:, 0], d.seq(x, c))
    assert torch.allclose(d.frame.net[-1](d.frame.features(x, c))[..., 0], d.frame(x, c))


def test_r1_penalty_closed_form():
    """Linear discriminators: the gradient of the logit is the weight, so R1 = |w|^2 (per frame)
    or T |w|^2 (a sequence logit summing T frames)."""
    w = torch.tensor([1.0, -2.0, 0.5])

    class Frame(torch.nn.Module):
        def forward(self, x, c):
            return (x * w).sum(-1)  # [B, T]

    class Seq(torch.nn.Module):
        def forward(self, x, c):
            return (x * w).sum((-1, -2))  # [B]

    x, c = torch.randn(4, 6, 3), torch.zeros(4, 2)
    assert M.r1_penalty(Frame(), x, c).item() == pytest.approx(5.25)
    assert M.r1_penalty(Seq(), x, c).item() == pytest.approx(6 * 5.25)
    assert not x.requires_grad  # the caller's tensor is left alone


def test_projection_discriminators_by_hand():
    """conditioning = "projection": logit = psi(phi(x)) + <W c, phi(x)>, the class is not in the input."""
    torch.manual_seed(0)
    d = M.Discriminators(5, 3, 8, conditioning="projection")
    assert d.seq.lstm.input_size == 5 and d.frame.net[0].in_features == 5
    x, c = torch.randn(2, 7, 5), torch.eye(3)[[0, 2]]
    h_s, h_f = d.seq.features(x, c), d.frame.features(x, c)
    # the embedding starts at zero: the class changes nothing yet
    assert torch.allclose(d.seq(x, c), d.seq.head(h_s)[:, 0])
    with torch.no_grad():
        d.seq.embed.weight.copy_(torch.arange(24.0).reshape(8, 3) / 10)
        d.frame.embed.weight.copy_(-torch.arange(24.0).reshape(8, 3) / 10)
    e = torch.arange(24.0).reshape(8, 3).T / 10  # row k: the embedding of class k
    want_s = d.seq.head(h_s)[:, 0] + (h_s * e[[0, 2]]).sum(-1)
    want_f = d.frame.net[-1](h_f)[..., 0] - (h_f * e[[0, 2]][:, None]).sum(-1)
    assert torch.allclose(d.seq(x, c), want_s, atol=1e-6)
    assert torch.allclose(d.frame(x, c), want_f, atol=1e-6)
    assert not torch.allclose(d.seq(x, torch.eye(3)[[1, 1]]), d.seq(x, c))
    with pytest.raises(ValueError):
        M.Discriminators(5, 3, 8, conditioning="film")


def test_shapes():
    torch.manual_seed(0)
    B, T, F, C = 3, 10, 22, 4
    cvae = M.CVAE(F, C, latent=8, hidden=16)
    disc = M.Discriminators(F, C, hidden=16)
    x = torch.randn(B, T, F)
    y = torch.tensor([0, 3, 1])
    x_hat, mu, logvar = cvae(x, y)
    assert x_hat.shape == (B, T, F) and mu.shape == (B, 8) and logvar.shape == (B, 8)
    c = cvae.one_hot(y)
    assert disc.seq(x, c).shape == (B,) and disc.frame(x, c).shape == (B, T)
    s = cvae.sample(y, 17, generator=torch.Generator().manual_seed(1))
    assert s.shape == (B, 17, F)
    assert torch.equal(s, cvae.sample(y, 17, generator=torch.Generator().manual_seed(1)))
    # the latent code matters: different z, different output
    assert not torch.allclose(s, cvae.sample(y, 17, generator=torch.Generator().manual_seed(2)))
    assert M.time_encoding(5, 4).shape == (5, 4)


# ---------------------------------------------------------------------------
# tiny training runs on the bundled sample (three HDM05 kicks)
# ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def sample_clips(sample_dir):
    from physaug.io.datasets import scan

    return scan(sample_dir / "hdm05", classes=["kickLFront1Reps"])


def _cfg(**kw):
    from physaug.augment.cvae.train import load_config

    return load_config("tiny", **kw)


def test_presets_load():
    from physaug.augment.cvae.train import load_config
    from physaug.errors import ValidationError

    paper = load_config("paper")
    assert (paper.lr, paper.epochs, paper.latent, paper.hidden, paper.adv_form) == (0.01, 6000, 128, 256, "minimax")
    assert (paper.w_recon, paper.w_prior, paper.w_adv_seq, paper.w_adv_frame) == (1.0, 1.0, 1.0, 1.0)
    fast = load_config("fast")
    assert (fast.latent, fast.hidden) == (128, 256)
    assert fast.spectral_norm and not paper.spectral_norm  # spectrally normalised D: the fast preset only
    assert fast.adv_project and not paper.adv_project  # fakes projected onto the data's manifold: the fast preset only
    # the fast preset's generator answers the frame discriminator only; both discriminators train
    assert fast.discriminators and (fast.w_adv_seq, fast.w_adv_frame) == (0.0, 0.01)
    with pytest.raises(ValidationError):
        load_config("nonexistent")
    with pytest.raises(ValidationError):
        load_config("tiny", adv_form="bogus")
    with pytest.raises(ValidationError, match="w_adv_sequence"):  # a misspelt setting: one error, not a TypeError
        load_config("tiny", w_adv_sequence=0.0)


_TRAIN_AND_HASH = """
import hashlib, sys
import torch
from physaug.augment.cvae.train import load_config, train
from physaug.io.datasets import scan
clips = scan(sys.argv[1], classes=["kickLFront1Reps", "grabHighR"])
cfg = load_config("tiny", epochs=1, adv_start_epoch=0)
p = train(clips, ["kickLFront1Reps", "grabHighR"], cfg, sys.argv[2], progress=False, resume=False)
b = torch.load(p, weights_only=False)
print(hashlib.sha1(b"".join(t.numpy().tobytes() for t in b["cvae"].values())).hexdigest())
"""


_AVX2_HOST = {"MKL_ENABLE_INSTRUCTIONS": "AVX2", "ONEDNN_MAX_CPU_ISA": "AVX2", "ATEN_CPU_CAPABILITY": "avx2"}


def _train_hash(sample_dir, out, env):
    import os
    import subprocess
    import sys

    src = str(Path(__file__).resolve().parents[1] / "src")
    from physaug import NUMERICS_ENV

    drop = {*NUMERICS_ENV, *_AVX2_HOST}
    e = {k: v for k, v in os.environ.items() if k not in drop}
    e.update(env, PYTHONPATH=src + os.pathsep + e.get("PYTHONPATH", ""))
    r = subprocess.run([sys.executable, "-c", _TRAIN_AND_HASH, str(sample_dir / "hdm05"), str(out)], env=e,
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    return r.stdout.split()[-1]


def test_same_seed_trains_the_same_weights_on_an_avx2_host(sample_dir, tmp_path):
    """The oracle is an AVX2 host, emulated by holding MKL, oneDNN and ATen to AVX2 kernels: with the portable numerics
    (``PHYSAUG_PORTABLE_NUMERICS=1``) this host trains the same weights, bit for bit. (On an AVX-512 host the test
    fails without them: the native kernels, the default, train other weights, checked below; on an AVX2 host both
    agree.)"""
    import physaug

    assert physaug.PORTABLE_NUMERICS == {"MKL_ENABLE_INSTRUCTIONS": "AVX2", "ONEDNN_MAX_CPU_ISA": "AVX2"}
    avx2_host = _train_hash(sample_dir, tmp_path / "avx2", _AVX2_HOST)  # all three libraries held to AVX2
    here = _train_hash(sample_dir, tmp_path / "here", {"PHYSAUG_PORTABLE_NUMERICS": "1"})
    assert here == avx2_host
    if torch.backends.cpu.get_cpu_capability() == "AVX512":  # the native kernels differ here: the fix is needed
        native = _train_hash(sample_dir, tmp_path / "native", {})
        assert native != avx2_host


def test_tiny_training_smoke(sample_clips, tmp_path):
    from physaug.augment.cvae.sample import generate, load_model
    from physaug.augment.cvae.train import train

    classes = ["kickLFront1Reps"]
    path = train(sample_clips, classes, _cfg(), tmp_path / "a", progress=False)
    for f in ("model.pt", "checkpoint.pt", "config.json", "log.jsonl", "reference_bd.asf"):
        assert (tmp_path / "a" / f).is_file(), f
    import json

    info = json.loads((tmp_path / "a" / "config.json").read_text())
    assert info["versions"]["torch"] == torch.__version__ and info["epochs_done"] == 3
    rows = [json.loads(r) for r in (tmp_path / "a" / "log.jsonl").read_text().splitlines()]
    assert [r["epoch"] for r in rows] == [0, 1, 2]
    assert all(np.isfinite(r[k]) for r in rows for k in ("recon", "prior", "adv_seq", "adv_frame", "d_seq"))
    b = load_model(path)
    ms = generate(b, "kickLFront1Reps", 3, seed=5)
    assert len(ms) == 3 and ms[0].n_frames == b.spec.length and ms[0].skeleton.name == b.reference.name
    assert ms[0].label == "kickLFront1Reps"
    again = generate(b, "kickLFront1Reps", 3, seed=5)
    assert all(np.allclose(a.rotations, c.rotations) for a, c in zip(ms, again))
    other = generate(b, "kickLFront1Reps", 3, seed=6)
    assert not np.allclose(ms[0].rotations, other[0].rotations)
    ms120 = generate(b, "kickLFront1Reps", 1, seed=5, fps=120.0)
    assert ms120[0].fps == 120.0 and ms120[0].n_frames == (b.spec.length - 1) * 4 + 1
    from physaug.errors import ValidationError

    with pytest.raises(ValidationError):
        generate(b, "walk", 1, seed=0)


def test_adv_project_shows_the_discriminators_projected_fakes(sample_clips, tmp_path):
    """With ``adv_project`` every fake both discriminators see, in their update and in the generator's,
    is a fixed point of the projection (on the manifold); without it the raw output is not."""
    from physaug.augment.cvae.manifold import FeatureProjector
    from physaug.augment.cvae.representation import Normalizer, ReprSpec
    from physaug.augment.cvae.train import build, epoch_windows, load_training_data, train_step
    from physaug.io import load_motion

    sk = load_motion(sample_clips[0].path).skeleton
    for on in (True, False):
        cfg = _cfg(adv_project=on, length=16)
        spec = ReprSpec.for_skeleton(sk, cfg.fps, cfg.length)
        data = load_training_data(sample_clips, ["kickLFront1Reps"], spec)
        norm = Normalizer.fit(data.features)
        proj = FeatureProjector(spec, sk, norm)
        cvae, disc, opt_g, opt_d = build(cfg, spec.n_features, 1)
        seen = []
        for d in (disc.seq, disc.frame):
            d.register_forward_pre_hook(lambda mod, args: seen.append(args[0].detach().clone()))
        x, y = epoch_windows(data, norm, cfg.length, 1, np.random.default_rng(0))
        x, y = torch.from_numpy(x[:4]), torch.from_numpy(y[:4])
        train_step(cvae, disc, opt_g, opt_d, x, y, cfg, torch.Generator().manual_seed(0), proj if on else None)
        fakes = [s for s in seen if not torch.equal(s, x)]
        assert len(fakes) == 4  # two discriminators, each in its own update and the generator's
        gaps = [float((proj(f) - f).abs().max()) for f in fakes]
        assert (max(gaps) < 1e-4) if on else (min(gaps) > 1e-3), gaps
    from physaug.augment.cvae.train import train

    p = train(sample_clips, ["kickLFront1Reps"], _cfg(adv_project=True, epochs=1), tmp_path / "m", progress=False)
    assert torch.load(p, weights_only=False)["config"]["adv_project"] is True


def test_same_seed_same_model_and_resume_after_kill(sample_clips, tmp_path):
    from physaug.augment.cvae.train import train

    classes = ["kickLFront1Reps"]
    cfg = _cfg(epochs=3, discriminators=True)
    train(sample_clips, classes, cfg, tmp_path / "full", progress=False)
    # "killed" after one epoch, then resumed
    train(sample_clips, classes, cfg, tmp_path / "killed", progress=False, stop_after_epochs=1)
    assert not (tmp_path / "killed" / "model.pt").exists()
    assert torch.load(tmp_path / "killed" / "checkpoint.pt", weights_only=False)["epoch"] == 1
    train(sample_clips, classes, cfg, tmp_path / "killed", progress=False)
    a = torch.load(tmp_path / "full" / "model.pt", weights_only=False)["cvae"]
    b = torch.load(tmp_path / "killed" / "model.pt", weights_only=False)["cvae"]
    assert all(torch.equal(a[k], b[k]) for k in a)
    # raising the epochs trains on from the checkpoint
    train(sample_clips, classes, _cfg(epochs=4, discriminators=True), tmp_path / "full", progress=False)
    assert torch.load(tmp_path / "full" / "model.pt", weights_only=False)["epoch"] == 4
    # a checkpoint of another config is refused
    from physaug.errors import ValidationError

    with pytest.raises(ValidationError):
        train(sample_clips, classes, _cfg(epochs=3, lr=0.002), tmp_path / "killed", progress=False)


def test_ema_update_by_hand():
    from physaug.augment.cvae.train import ema_update

    ema = {"w": torch.tensor([1.0, 2.0]), "n": torch.tensor(3)}
    ema_update(ema, {"w": torch.tensor([3.0, -2.0]), "n": torch.tensor(7)}, 0.75)
    assert torch.allclose(ema["w"], torch.tensor([0.75 * 1 + 0.25 * 3, 0.75 * 2 - 0.25 * 2])) and int(ema["n"]) == 7


def test_ema_weights_are_sampled_and_resumed(sample_clips, tmp_path):
    """model.pt holds the averaged weights; decay -> 0 gives the last weights (the checkpoint's); a
    killed and resumed run averages the same way as an uninterrupted one."""
    from physaug.augment.cvae.train import train
    from physaug.errors import ValidationError

    classes = ["kickLFront1Reps"]
    train(sample_clips, classes, _cfg(epochs=2, ema_decay=0.9), tmp_path / "e", progress=False)
    m = torch.load(tmp_path / "e" / "model.pt", weights_only=False)
    ck = torch.load(tmp_path / "e" / "checkpoint.pt", weights_only=False)
    assert "ema" not in m and any(not torch.equal(m["cvae"][k], ck["cvae"][k]) for k in m["cvae"])
    assert all(torch.equal(m["cvae"][k], ck["ema"][k]) for k in m["cvae"])
    train(sample_clips, classes, _cfg(epochs=2, ema_decay=1e-12), tmp_path / "z", progress=False)
    z = torch.load(tmp_path / "z" / "model.pt", weights_only=False)["cvae"]
    last = torch.load(tmp_path / "z" / "checkpoint.pt", weights_only=False)["cvae"]
    assert all(torch.allclose(z[k].float(), last[k].float(), atol=1e-6) for k in z)
    train(sample_clips, classes, _cfg(epochs=2, ema_decay=0.9), tmp_path / "k", progress=False, stop_after_epochs=1)
    train(sample_clips, classes, _cfg(epochs=2, ema_decay=0.9), tmp_path / "k", progress=False)
    k = torch.load(tmp_path / "k" / "model.pt", weights_only=False)["cvae"]
    assert all(torch.equal(k[n], m["cvae"][n]) for n in k)
    with pytest.raises(ValidationError):
        _cfg(ema_decay=1.0).validate()


@pytest.mark.parametrize("conditioning", ["concat", "projection"])
def test_spectral_norm_makes_each_weight_1_lipschitz(conditioning):
    """Oracle: the largest singular value (torch.linalg.matrix_norm, ord 2) of every weight the discriminators
    use. After a few training-mode forward passes (one power iteration each) each Linear and LSTM weight has
    spectral norm 1 (the projection embedding, which starts at zero, is left out); without the option they
    keep their initial norms."""
    from physaug.augment.cvae.model import Discriminators, spectral_normed

    torch.manual_seed(0)
    d = Discriminators(7, 3, hidden=16, conditioning=conditioning, spectral_norm=True)
    plain = Discriminators(7, 3, hidden=16, conditioning=conditioning)
    names = spectral_normed(d)
    n_linear = sum(isinstance(m, torch.nn.Linear) and not n.endswith("embed") for n, m in d.named_modules())
    assert len(names) == n_linear + 2 and not any("embed" in n for n in names)
    x, c = torch.randn(4, 9, 7), torch.eye(3)[[0, 1, 2, 0]]
    for _ in range(30):
        d.seq(x, c), d.frame(x, c)

    def weight(mod, name):
        m, _, w = name.rpartition(".")
        return getattr(dict(mod.named_modules())[m], w)

    for n in names:
        assert abs(float(torch.linalg.matrix_norm(weight(d, n).detach(), 2)) - 1.0) < 1e-3, n
    assert max(abs(float(torch.linalg.matrix_norm(weight(plain, n).detach(), 2)) - 1.0) for n in names) > 0.1


def test_spectral_norm_training_resumes_bit_for_bit(sample_clips, tmp_path):
    """A killed and resumed run with spectrally normalised discriminators (their power-iteration vectors are in
    the checkpoint) ends with the same weights as an uninterrupted one, and differs from a run without."""
    from physaug.augment.cvae.train import train

    classes = ["kickLFront1Reps"]
    cfg = _cfg(epochs=2, discriminators=True, spectral_norm=True)
    train(sample_clips, classes, cfg, tmp_path / "full", progress=False)
    train(sample_clips, classes, cfg, tmp_path / "k", progress=False, stop_after_epochs=1)
    train(sample_clips, classes, cfg, tmp_path / "k", progress=False)
    train(sample_clips, classes, _cfg(epochs=2, discriminators=True), tmp_path / "plain", progress=False)
    a, b, p = (torch.load(tmp_path / n / "model.pt", weights_only=False) for n in ("full", "k", "plain"))
    assert all(torch.equal(a["cvae"][k], b["cvae"][k]) for k in a["cvae"])
    assert all(torch.equal(a["disc"][k], b["disc"][k]) for k in a["disc"])
    assert any("_u" in k for k in a["disc"])
    assert any(not torch.equal(a["cvae"][k], p["cvae"][k]) for k in a["cvae"])


def test_ablation_without_discriminators(sample_clips, tmp_path):
    from physaug.augment.cvae.train import train

    train(sample_clips, ["kickLFront1Reps"], _cfg(epochs=1, discriminators=False), tmp_path, progress=False)
    ck = torch.load(tmp_path / "model.pt", weights_only=False)
    assert ck["disc"] is None
    import json

    row = json.loads((tmp_path / "log.jsonl").read_text().splitlines()[0])
    assert "adv_seq" not in row and "recon" in row


def test_adversarial_warm_up(sample_clips, tmp_path):
    """adv_start_epoch = 2: epochs 0-1 train the plain CVAE (the discriminators stay at their
    initial weights), epoch 2 on trains them too."""
    import json

    from physaug.augment.cvae.train import train

    train(sample_clips, ["kickLFront1Reps"], _cfg(epochs=2, adv_start_epoch=2), tmp_path / "w", progress=False)
    train(sample_clips, ["kickLFront1Reps"], _cfg(epochs=2, discriminators=False), tmp_path / "p", progress=False)
    a = torch.load(tmp_path / "w" / "model.pt", weights_only=False)
    b = torch.load(tmp_path / "p" / "model.pt", weights_only=False)
    rows = [json.loads(r) for r in (tmp_path / "w" / "log.jsonl").read_text().splitlines()]
    assert all("d_seq" not in r for r in rows)
    # the warm-up is the plain CVAE: the same losses epoch for epoch
    rows_p = [json.loads(r) for r in (tmp_path / "p" / "log.jsonl").read_text().splitlines()]
    assert [r["recon"] for r in rows] == pytest.approx([r["recon"] for r in rows_p], rel=1e-6)
    d0 = {k: v.clone() for k, v in a["disc"].items()}
    train(sample_clips, ["kickLFront1Reps"], _cfg(epochs=3, adv_start_epoch=2), tmp_path / "w", progress=False)
    c = torch.load(tmp_path / "w" / "model.pt", weights_only=False)
    rows = [json.loads(r) for r in (tmp_path / "w" / "log.jsonl").read_text().splitlines()]
    assert "d_seq" in rows[2] and np.isfinite(rows[2]["adv_seq"])
    assert any(not torch.equal(d0[k], c["disc"][k]) for k in d0)
    assert b["disc"] is None
    from physaug.errors import ValidationError

    with pytest.raises(ValidationError):
        _cfg(adv_start_epoch=-1)


def test_discriminators_on_prior_samples_only(sample_clips, tmp_path):
    """adv_fakes = "prior": the discriminators train and the generator gets their gradient;
    a checkpoint of the other setting is not resumed."""
    import json

    from physaug.augment.cvae.train import train
    from physaug.errors import ValidationError

    train(sample_clips, ["kickLFront1Reps"], _cfg(epochs=2, adv_fakes="prior"), tmp_path / "p", progress=False)
    rows = [json.loads(r) for r in (tmp_path / "p" / "log.jsonl").read_text().splitlines()]
    assert all(np.isfinite(r["d_seq"]) and np.isfinite(r["adv_frame"]) for r in rows)
    both = torch.load(tmp_path / "p" / "model.pt", weights_only=False)
    train(sample_clips, ["kickLFront1Reps"], _cfg(epochs=2), tmp_path / "b", progress=False)
    other = torch.load(tmp_path / "b" / "model.pt", weights_only=False)
    assert any(not torch.equal(both["cvae"][k], other["cvae"][k]) for k in both["cvae"])
    with pytest.raises(ValidationError):
        train(sample_clips, ["kickLFront1Reps"], _cfg(epochs=3), tmp_path / "p", progress=False)
    with pytest.raises(ValidationError):
        _cfg(adv_fakes="recon")


def test_mismatched_class_negatives(sample_dir, tmp_path):
    """mismatch_weight > 0 (GAN-CLS): two classes, the mismatch term is logged and finite, the weights
    differ from the run without it; unconditional discriminators cannot use it."""
    import json

    from physaug.augment.cvae.train import train
    from physaug.errors import ValidationError
    from physaug.io.datasets import scan

    clips = scan(sample_dir / "hdm05", classes=["kickLFront1Reps", "grabHighR"])
    classes = ["kickLFront1Reps", "grabHighR"]
    train(clips, classes, _cfg(epochs=2, mismatch_weight=1.0), tmp_path / "mm", progress=False)
    rows = [json.loads(r) for r in (tmp_path / "mm" / "log.jsonl").read_text().splitlines()]
    assert rows and all(np.isfinite(r["d_mismatch"]) and r["d_mismatch"] > 0 for r in rows)
    train(clips, classes, _cfg(epochs=2), tmp_path / "plain", progress=False)
    a = torch.load(tmp_path / "mm" / "model.pt", weights_only=False)["cvae"]
    b = torch.load(tmp_path / "plain" / "model.pt", weights_only=False)["cvae"]
    assert any(not torch.equal(a[k], b[k]) for k in a)
    with pytest.raises(ValidationError, match="conditional"):
        _cfg(mismatch_weight=1.0, conditional_discriminators=False)
    with pytest.raises(ValidationError):
        _cfg(mismatch_weight=-1.0)


@pytest.mark.parametrize("fakes", ["prior", "both"])
def test_feature_matching_generator_term(sample_clips, tmp_path, fakes):
    """adv_form = "feature_matching": finite, non-negative generator terms; the discriminators
    still train on the GAN value; the weights differ from the non-saturating run."""
    import json

    from physaug.augment.cvae.train import train

    train(sample_clips, ["kickLFront1Reps"], _cfg(epochs=2, adv_fakes=fakes, adv_form="feature_matching"),
          tmp_path / "fm", progress=False)
    rows = [json.loads(r) for r in (tmp_path / "fm" / "log.jsonl").read_text().splitlines()]
    assert all(r["adv_seq"] >= 0 and r["adv_frame"] >= 0 and np.isfinite(r["d_seq"]) for r in rows)
    train(sample_clips, ["kickLFront1Reps"], _cfg(epochs=2, adv_fakes=fakes), tmp_path / "ns", progress=False)
    a = torch.load(tmp_path / "fm" / "model.pt", weights_only=False)["cvae"]
    b = torch.load(tmp_path / "ns" / "model.pt", weights_only=False)["cvae"]
    assert any(not torch.equal(a[k], b[k]) for k in a)


def test_cli_train_and_augment(sample_dir, tmp_path):
    from physaug.cli import main
    from physaug.evaluate.recognition import read_manifest
    from physaug.io import load_motion

    assert main(["train-cvae", "--data", str(sample_dir / "hdm05"), "--classes", "kickLFront1Reps", "--out",
                 str(tmp_path / "m"), "--config", "tiny", "--epochs", "1", "--quiet"]) == 0
    out = tmp_path / "gen"
    assert main(["augment-cvae", "--model", str(tmp_path / "m" / "model.pt"), "--class", "kickLFront1Reps",
                 "--n", "2", "--seed", "3", "--out", str(out)]) == 0
    rows = read_manifest(out)
    assert len(rows) == 2 and all(l == "kickLFront1Reps" for _, l in rows)
    assert rows[0][0].suffix == ".amc"
    m = load_motion(rows[0][0])
    assert m.fps == 120.0 and m.skeleton.n_joints == 38
    # another format adds rows; the same call again (a rerun after a kill) adds none
    for _ in range(2):
        assert main(["augment-cvae", "--model", str(tmp_path / "m" / "model.pt"), "--class", "kickLFront1Reps",
                     "--n", "2", "--seed", "3", "--out", str(out), "--format", "npz"]) == 0
    assert len(read_manifest(out)) == 4
    assert main(["augment-cvae", "--model", str(tmp_path / "nope.pt"), "--class", "x", "--out", str(out)]) == 1
