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
