"""Sampling a trained CVAE: ``z ~ N(0, I)`` per motion, decoded onto a skeleton.

The decoded skeleton is the model's *reference skeleton* (the ASF of the
training actor named by ``reference_actor``, stored in the model) unless
another is given; rotations are skeleton-independent, the root height and
velocity are in metres as the training actors moved (not rescaled).
"""
from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from physaug.errors import ValidationError
from physaug.types import Motion, Skeleton


@dataclass
class CVAEBundle:
    cvae: Any
    spec: Any
    normalizer: Any
    classes: list[str]
    config: dict[str, Any]
    reference: Skeleton
    path: str
    epoch: int
    seconds: float


def load_model(path: str | os.PathLike) -> CVAEBundle:
    """A model written by :func:`physaug.augment.cvae.train.train` (``model.pt`` or ``checkpoint.pt``)."""
    import torch

    from physaug.augment.cvae.model import CVAE
    from physaug.augment.cvae.representation import Normalizer, ReprSpec
    from physaug.io import load_asf

    p = Path(path)
    if not p.is_file():
        raise ValidationError(f"cvae model {str(p)!r} does not exist")
    try:
        ck = torch.load(p, weights_only=False, map_location="cpu")
        a = ck["model_args"]
    except Exception as e:  # noqa: BLE001 - any unreadable file
        raise ValidationError(f"{p}: not a physaug CVAE model ({e})") from None
    cvae = CVAE(a["n_features"], a["n_classes"], a["latent"], a["hidden"], a["layers"])
    cvae.load_state_dict(ck["cvae"])
    cvae.eval()
    with tempfile.TemporaryDirectory() as d:
        asf = Path(d) / ck.get("reference_asf_name", "reference.asf")
        asf.write_text(ck["reference_asf"], encoding="latin-1")
        ref = load_asf(asf)
    return CVAEBundle(cvae, ReprSpec.from_dict(ck["spec"]), Normalizer.from_dict(ck["normalizer"]),
                      list(ck["classes"]), ck["config"], ref, str(p), int(ck["epoch"]), float(ck["seconds"]))


def sample_features(bundle: CVAEBundle, label: str, n: int, seed: int, length: int | None = None) -> np.ndarray:
    """``[n, T, F]`` de-normalised features of ``n`` samples of class ``label``."""
    import torch

    if label not in bundle.classes:
        raise ValidationError(f"class {label!r} is not one the model was trained on ({', '.join(bundle.classes)})")
    torch.set_num_threads(min(2, torch.get_num_threads()))
    gen = torch.Generator().manual_seed(int(seed))
    y = torch.full((int(n),), bundle.classes.index(label), dtype=torch.long)
    x = bundle.cvae.sample(y, int(length or bundle.spec.length), generator=gen).double().numpy()
    return bundle.normalizer.inverse(x)


def generate(bundle: CVAEBundle, label: str, n: int, seed: int, *, skeleton: Skeleton | None = None,
             fps: float | None = None, length: int | None = None) -> list[Motion]:
    """``n`` Motions of class ``label`` (same ``seed``, same motions), at ``fps`` (default: the model's)."""
    from physaug.augment.cvae.representation import decode
    from physaug.kinematics.fk import resample

    sk = skeleton or bundle.reference
    feats = sample_features(bundle, label, n, seed, length)
    out = []
    for i, f in enumerate(feats):
        m = decode(f, bundle.spec, sk, label=label, actor=None,
                   meta={"method": "cvae", "model": bundle.path, "seed": int(seed), "index": i})
        if fps and abs(fps - m.fps) > 1e-9:
            m = resample(m, fps)
        out.append(m)
    return out


def reconstruct(bundle: CVAEBundle, motions: Sequence[Motion], labels: Sequence[str], seed: int = 0) -> np.ndarray:
    """``[N, T, F]`` de-normalised reconstructions of the centred window of each motion."""
    import torch

    from physaug.augment.cvae.representation import crop_or_pad, encode

    x = np.stack([bundle.normalizer(crop_or_pad(encode(m, bundle.spec), bundle.spec.length)) for m in motions])
    y = torch.tensor([bundle.classes.index(l) for l in labels])
    with torch.no_grad():
        x_hat, _, _ = bundle.cvae(torch.from_numpy(x).float(), y, generator=torch.Generator().manual_seed(seed))
    return bundle.normalizer.inverse(x_hat.double().numpy())


@dataclass(frozen=True)
class NearLatents:
    """Latents drawn near the encodings of given motions (MotionAug's "sampling near samples")."""

    z: np.ndarray  #: [n, latent]
    source: np.ndarray  #: [n] index of the motion each latent was drawn near
    mu: np.ndarray  #: [N, latent] the motions' encoding means
    sigma: np.ndarray  #: [N, latent] the motions' encoding standard deviations


def latents_near(bundle: CVAEBundle, motions: Sequence[Motion], labels: Sequence[str], n: int, seed: int, *,
                 scale: float = 1.0) -> NearLatents:
    """``n`` latents, the ``k``-th near motion ``k mod N``: ``z = mu + scale * sigma * eps``, ``eps ~ N(0, I)``,
    with ``(mu, sigma)`` the encoder's posterior of the motion's centred window (``scale = 1``: a draw from
    ``q(z | x, c)``; ``0``: its mean)."""
    import torch

    from physaug.augment.cvae.representation import crop_or_pad, encode

    if not motions or len(motions) != len(labels):
        raise ValidationError(f"sampling near samples: {len(motions)} motions for {len(labels)} labels")
    if scale < 0:
        raise ValidationError(f"sampling near samples: scale must be >= 0, got {scale}")
    bad = sorted({lab for lab in labels if lab not in bundle.classes})
    if bad:
        raise ValidationError(f"classes {bad} are not ones the model was trained on ({', '.join(bundle.classes)})")
    x = np.stack([bundle.normalizer(crop_or_pad(encode(m, bundle.spec), bundle.spec.length)) for m in motions])
    y = torch.tensor([bundle.classes.index(lab) for lab in labels])
    with torch.no_grad():
        mu, logvar = bundle.cvae.encoder(torch.from_numpy(x).float(), bundle.cvae.one_hot(y))
    mu, sigma = mu.double().numpy(), np.exp(0.5 * logvar.double().numpy())
    src = np.arange(int(n)) % len(motions)
    eps = np.random.default_rng([int(seed), 104729]).standard_normal((int(n), mu.shape[1]))
    return NearLatents(mu[src] + float(scale) * sigma[src] * eps, src, mu, sigma)


def generate_near(bundle: CVAEBundle, motions: Sequence[Motion], labels: Sequence[str], n: int, seed: int, *,
                  scale: float = 1.0, names: Sequence[str] | None = None, skeleton: Skeleton | None = None,
                  fps: float | None = None, length: int | None = None) -> list[Motion]:
    """``n`` Motions decoded from :func:`latents_near` (same ``seed``, same motions). Each records the motion
    it was sampled near in ``meta["source_take"]`` (``names[i]``, default the motion's file stem) and has
    that motion's class and actor."""
    import torch

    from physaug.augment.cvae.representation import decode
    from physaug.kinematics.fk import resample

    lat = latents_near(bundle, motions, labels, n, seed, scale=scale)
    names = list(names) if names is not None else [Path(m.source).stem if m.source else f"motion{i}"
                                                   for i, m in enumerate(motions)]
    if len(names) != len(motions):
        raise ValidationError(f"sampling near samples: {len(names)} names for {len(motions)} motions")
    y = torch.tensor([bundle.classes.index(labels[i]) for i in lat.source])
    with torch.no_grad():
        x = bundle.cvae.decoder(torch.from_numpy(lat.z).float(), bundle.cvae.one_hot(y),
                                int(length or bundle.spec.length)).double().numpy()
    feats = bundle.normalizer.inverse(x)
    sk = skeleton or bundle.reference
    out = []
    for k, (f, i) in enumerate(zip(feats, lat.source)):
        m = decode(f, bundle.spec, sk, label=labels[i], actor=motions[i].actor,
                   meta={"method": "cvae_near", "model": bundle.path, "seed": int(seed), "index": k,
                         "scale": float(scale), "source_take": names[i]})
        if fps and abs(fps - m.fps) > 1e-9:
            m = resample(m, fps)
        out.append(m)
    return out
