"""The CVAE of the paper: LSTM encoder and decoder conditioned on a one-hot class, a
sequence discriminator ``Dis^s`` (LSTM over the whole window) and a frame
discriminator ``Dis^f`` (MLP over single poses), and the loss terms

``L = L_recon + L_prior + L_adv^s + L_adv^f``

with the standard GAN value ``E[log D(x)] + E[log(1 - D(G(z)))]`` as the
adversarial terms (the paper prints ``1 - log D``; we use ``log(1 - D)``).
The discriminators maximise the value, the encoder/decoder minimise it
(``adv_form="minimax"``), or minimise ``-log D(G(z))`` instead
(``adv_form="nonsaturating"``, Goodfellow et al. 2014's practical variant).

Scaling, per window of ``T`` frames and ``F`` features (documented in docs/cvae.md):

* ``L_recon`` = mean over batch, frames and features of ``(x - x_hat)^2`` on
  normalised features;
* ``L_prior`` = ``KL(q(z|x,c) || N(0, I))`` summed over latent dims, averaged
  over the batch and divided by ``T * F`` (so both terms are per element, in
  the ratio of a unit-variance Gaussian ELBO up to the factor 1/2);
* ``L_adv^s``, ``L_adv^f`` = the GAN value, averaged over windows (``Dis^s``)
  or frames (``Dis^f``).

torch is imported at module level: import this module only where torch is needed.
"""
from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn


def time_encoding(T: int, n: int = 4, device=None) -> torch.Tensor:
    """``[T, n]`` phase features ``sin/cos(pi k t / T)`` for ``k = 1 .. n/2``."""
    t = torch.arange(T, dtype=torch.float32, device=device)[:, None] / max(T, 1)
    k = torch.arange(1, n // 2 + 1, dtype=torch.float32, device=device)[None] * math.pi
    return torch.cat([torch.sin(k * t), torch.cos(k * t)], dim=1)


class Encoder(nn.Module):
    """``q(z | x, c)``: LSTM over ``[x_t, c]``; its last hidden state gives ``mu, logvar``."""

    def __init__(self, n_features: int, n_classes: int, latent: int = 128, hidden: int = 256, layers: int = 1):
        super().__init__()
        self.lstm = nn.LSTM(n_features + n_classes, hidden, num_layers=layers, batch_first=True)
        self.mu = nn.Linear(hidden, latent)
        self.logvar = nn.Linear(hidden, latent)

    def forward(self, x: torch.Tensor, c: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        B, T, _ = x.shape
        _, (h, _) = self.lstm(torch.cat([x, c[:, None].expand(B, T, c.shape[-1])], dim=-1))
        h = h[-1]
        return self.mu(h), self.logvar(h).clamp(-10.0, 10.0)


class Decoder(nn.Module):
    """``p(x | z, c)``: ``[z, c]`` sets the LSTM's initial state and is its input at every
    frame, with a phase encoding of the frame index; a linear layer gives the features."""

    def __init__(self, n_features: int, n_classes: int, latent: int = 128, hidden: int = 256, layers: int = 1,
                 n_time: int = 4):
        super().__init__()
        self.layers, self.hidden, self.n_time = layers, hidden, n_time
        self.init = nn.Linear(latent + n_classes, 2 * layers * hidden)
        self.lstm = nn.LSTM(latent + n_classes + n_time, hidden, num_layers=layers, batch_first=True)
        self.out = nn.Linear(hidden, n_features)

    def forward(self, z: torch.Tensor, c: torch.Tensor, T: int) -> torch.Tensor:
        B = z.shape[0]
        zc = torch.cat([z, c], dim=-1)
        hc = torch.tanh(self.init(zc)).view(B, 2, self.layers, self.hidden)
        h0 = hc[:, 0].transpose(0, 1).contiguous()
        c0 = hc[:, 1].transpose(0, 1).contiguous()
        inp = torch.cat([zc[:, None].expand(B, T, zc.shape[-1]),
                         time_encoding(T, self.n_time, z.device)[None].expand(B, T, self.n_time)], dim=-1)
        y, _ = self.lstm(inp, (h0, c0))
        return self.out(y)


#: how a discriminator reads the class: appended to its input ("concat"), or as a projection
#: term ``<embed(c), phi(x)>`` added to its logit (Miyato & Koyama 2018's projection discriminator)
CONDITIONINGS = ("concat", "projection")


class _Conditioned(nn.Module):
    """Shared class conditioning of the discriminators: ``conditional`` and ``conditioning``."""

    def _setup(self, n_classes: int, hidden: int, conditional: bool, conditioning: str) -> int:
        if conditioning not in CONDITIONINGS:
            raise ValueError(f"conditioning must be one of {CONDITIONINGS}, got {conditioning!r}")
        self.conditional, self.conditioning = bool(conditional), conditioning
        self.concat = self.conditional and conditioning == "concat"
        self.embed = None
        if self.conditional and not self.concat:
            self.embed = nn.Linear(n_classes, hidden, bias=False)
            nn.init.zeros_(self.embed.weight)  # starts unconditional; the class term is learnt
        return n_classes if self.concat else 0

    def _input(self, x: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        if self.concat:
            return torch.cat([x, c[:, None].expand(x.shape[0], x.shape[1], c.shape[-1])], dim=-1)
        return x

    def _logit(self, out: torch.Tensor, h: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        """``out [B, ..., 1]`` the unconditional head's output; ``h [B, ..., H]`` its input."""
        logit = out[..., 0]
        if self.embed is not None:
            e = self.embed(c)
            logit = logit + (h * (e[:, None] if h.dim() == 3 else e)).sum(-1)
        return logit


class SequenceDiscriminator(_Conditioned):
    """``Dis^s``: LSTM over the whole window (and the class), a logit per window."""

    def __init__(self, n_features: int, n_classes: int, hidden: int = 256, conditional: bool = True,
                 conditioning: str = "concat"):
        super().__init__()
        extra = self._setup(n_classes, hidden, conditional, conditioning)
        self.lstm = nn.LSTM(n_features + extra, hidden, batch_first=True)
        self.head = nn.Linear(hidden, 1)

    def features(self, x: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        """``[B, hidden]`` the last hidden state (the head's input)."""
        _, (h, _) = self.lstm(self._input(x, c))
        return h[-1]

    def forward(self, x: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        h = self.features(x, c)
        return self._logit(self.head(h), h, c)


class FrameDiscriminator(_Conditioned):
    """``Dis^f``: MLP over single poses (and the class), a logit per frame."""

    def __init__(self, n_features: int, n_classes: int, hidden: int = 256, conditional: bool = True,
                 conditioning: str = "concat"):
        super().__init__()
        extra = self._setup(n_classes, hidden, conditional, conditioning)
        self.net = nn.Sequential(nn.Linear(n_features + extra, hidden), nn.LeakyReLU(0.2),
                                 nn.Linear(hidden, hidden), nn.LeakyReLU(0.2), nn.Linear(hidden, 1))

    def features(self, x: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        """``[B, T, hidden]`` the last hidden layer's activations (the output layer's input)."""
        return self.net[:-1](self._input(x, c))

    def forward(self, x: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        h = self.features(x, c)
        return self._logit(self.net[-1](h), h, c)  # [B, T]


class CVAE(nn.Module):
    def __init__(self, n_features: int, n_classes: int, latent: int = 128, hidden: int = 256, layers: int = 1):
        super().__init__()
        self.n_features, self.n_classes, self.latent = n_features, n_classes, latent
        self.encoder = Encoder(n_features, n_classes, latent, hidden, layers)
        self.decoder = Decoder(n_features, n_classes, latent, hidden, layers)

    def one_hot(self, labels: torch.Tensor) -> torch.Tensor:
        return F.one_hot(labels.long(), self.n_classes).float()

    def forward(self, x: torch.Tensor, labels: torch.Tensor, generator: torch.Generator | None = None):
        """``(x_hat, mu, logvar)``: reconstruction with the reparameterisation trick."""
        c = self.one_hot(labels)
        mu, logvar = self.encoder(x, c)
        eps = torch.randn(mu.shape, generator=generator, device=mu.device)
        z = mu + eps * torch.exp(0.5 * logvar)
        return self.decoder(z, c, x.shape[1]), mu, logvar

    @torch.no_grad()
    def sample(self, labels: torch.Tensor, T: int, generator: torch.Generator | None = None) -> torch.Tensor:
        """``[B, T, F]`` normalised features decoded from ``z ~ N(0, I)``."""
        z = torch.randn((labels.shape[0], self.latent), generator=generator)
        return self.decoder(z, self.one_hot(labels), T)


class Discriminators(nn.Module):
    def __init__(self, n_features: int, n_classes: int, hidden: int = 256, conditional: bool = True,
                 conditioning: str = "concat", spectral_norm: bool = False):
        super().__init__()
        self.seq = SequenceDiscriminator(n_features, n_classes, hidden, conditional, conditioning)
        self.frame = FrameDiscriminator(n_features, n_classes, hidden, conditional, conditioning)
        if spectral_norm:
            apply_spectral_norm(self)


def spectral_normed(disc: nn.Module) -> list[str]:
    """Names (``module.weight``) of the weights of ``disc`` that :func:`apply_spectral_norm` normalises."""
    out = []
    for name, mod in disc.named_modules():
        if name.endswith("embed"):
            continue
        if isinstance(mod, nn.Linear):
            out.append(f"{name}.weight")
        elif isinstance(mod, nn.LSTM):
            out += [f"{name}.{w}" for w in ("weight_ih_l0", "weight_hh_l0")]
    return out


def apply_spectral_norm(disc: nn.Module) -> nn.Module:
    """Spectral normalisation (Miyato et al. 2018) of every weight matrix of the discriminators ``disc``: each
    Linear layer's weight and each LSTM's input and recurrent weights are divided by their largest singular value
    (one power iteration per training forward pass), so that every layer is 1-Lipschitz. The projection
    embedding ``W`` of ``discriminator_conditioning = "projection"`` is left as it is: it starts at zero, whose
    spectral norm is 0. In place; returns ``disc``."""
    from torch.nn.utils.parametrizations import spectral_norm

    mods = dict(disc.named_modules())
    for full in spectral_normed(disc):
        mod_name, _, w = full.rpartition(".")
        spectral_norm(mods[mod_name], name=w)
    return disc


# ---------------------------------------------------------------------------
# loss terms
# ---------------------------------------------------------------------------
def recon_loss(x: torch.Tensor, x_hat: torch.Tensor) -> torch.Tensor:
    """``L_recon``: mean squared error over every element."""
    return torch.mean((x - x_hat) ** 2)


def kl_divergence(mu: torch.Tensor, logvar: torch.Tensor) -> torch.Tensor:
    """``[B]`` ``KL(N(mu, exp(logvar)) || N(0, I))`` summed over latent dims."""
    return 0.5 * torch.sum(mu ** 2 + torch.exp(logvar) - 1.0 - logvar, dim=-1)


def prior_loss(mu: torch.Tensor, logvar: torch.Tensor, n_elements: int) -> torch.Tensor:
    """``L_prior``: batch-mean KL divided by the elements per window ``T * F``."""
    return kl_divergence(mu, logvar).mean() / float(n_elements)


def gan_value(real_logits: torch.Tensor, fake_logits: torch.Tensor) -> torch.Tensor:
    """``E[log D(x)] + E[log(1 - D(G(z)))]`` with ``D = sigmoid(logit)`` (computed stably)."""
    return torch.mean(F.logsigmoid(real_logits)) + torch.mean(F.logsigmoid(-fake_logits))


def discriminator_loss(real_logits: torch.Tensor, fake_logits: torch.Tensor) -> torch.Tensor:
    """What a discriminator minimises: ``-gan_value`` (binary cross-entropy)."""
    return -gan_value(real_logits, fake_logits)


def mismatch_loss(logits: torch.Tensor) -> torch.Tensor:
    """What a discriminator minimises for real inputs shown with a wrong class (fakes): ``-E[log(1 - D)]``."""
    return -torch.mean(F.logsigmoid(-logits))


def generator_adv_loss(fake_logits: torch.Tensor, form: str = "minimax") -> torch.Tensor:
    """The generator's adversarial term: ``E[log(1 - D(G(z)))]`` (``"minimax"``, the
    value's fake part) or ``-E[log D(G(z))]`` (``"nonsaturating"``)."""
    if form == "minimax":
        return torch.mean(F.logsigmoid(-fake_logits))
    if form == "nonsaturating":
        return -torch.mean(F.logsigmoid(fake_logits))
    raise ValueError(f"adv_form must be 'minimax' or 'nonsaturating', got {form!r}")


def r1_penalty(disc: nn.Module, x: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
    """Mescheder et al. (2018)'s R1 term ``E ||grad_x D(x)||^2`` on real inputs ``x [B, T, F]``
    (the logit's gradient; for a frame discriminator per frame, then averaged over frames)."""
    x = x.detach().requires_grad_(True)
    logits = disc(x, c)
    (g,) = torch.autograd.grad(logits.sum(), x, create_graph=True)
    per = g.pow(2).sum(-1)  # [B, T]: a sequence logit's gradient spreads over the frames
    return per.sum(-1).mean() if logits.dim() == 1 else per.mean()


def feature_matching_loss(real_features: torch.Tensor, fake_features: torch.Tensor) -> torch.Tensor:
    """Salimans et al. (2016)'s generator term: ``|| E[f(x)] - E[f(G(z))] ||^2`` of a discriminator's
    last hidden features ``f`` (batch means; a frame discriminator's frames are pooled with its
    batch). The real side is a constant target (no gradient)."""
    r = real_features.detach().reshape(-1, real_features.shape[-1]).mean(0)
    f = fake_features.reshape(-1, fake_features.shape[-1]).mean(0)
    return torch.sum((r - f) ** 2)
