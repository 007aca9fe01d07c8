"""Recogniser-based evaluation of generated motions, as Action2Motion (Guo et al. 2020) and
ACTOR (Petrovich et al. 2021) do.

* An action recogniser (a GRU classifier) trained on real motions of the
  training actors only, on the CVAE's representation
  (:mod:`physaug.augment.cvae.representation`: heading-frame root velocity,
  root height, 6-D joint rotations; windows of ``length`` frames at ``fps``).
* For a set of motions: **recognition accuracy** (is the intended class
  recognised?), **FID** between the recogniser's features of the set and of real
  motions, **diversity** (mean feature distance between two random subsets of
  ``S_d`` motions of any class) and **multimodality** (the same within each
  class, ``S_l`` pairs, averaged over classes).

A motion longer than the window is cut into windows with stride ``length/2``;
its class probabilities and features are the mean over its windows. A shorter
one is padded by holding its first and last pose (as in training).
"""
from __future__ import annotations

import logging
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from physaug.errors import ValidationError
from physaug.types import Motion

log = logging.getLogger("physaug.evaluate")


@dataclass
class RecogniserConfig:
    fps: float = 30.0
    length: int = 96
    hidden: int = 128
    layers: int = 2
    feature_dim: int = 64
    dropout: float = 0.2
    epochs: int = 12
    batch_size: int = 32
    crops_per_clip: int = 4
    lr: float = 1e-3
    weight_decay: float = 1e-4
    seed: int = 0
    threads: int = 1


def _torch_modules():
    import torch
    from torch import nn

    class GRURecogniser(nn.Module):
        """GRU over the window; the last hidden state -> a feature vector -> class logits."""

        def __init__(self, n_features: int, n_classes: int, hidden: int, layers: int, feature_dim: int,
                     dropout: float):
            super().__init__()
            self.gru = nn.GRU(n_features, hidden, num_layers=layers, batch_first=True,
                              dropout=dropout if layers > 1 else 0.0)
            self.feat = nn.Linear(hidden, feature_dim)
            self.drop = nn.Dropout(dropout)
            self.cls = nn.Linear(feature_dim, n_classes)

        def features(self, x: torch.Tensor) -> torch.Tensor:
            _, h = self.gru(x)
            return self.feat(h[-1])

        def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
            f = self.features(x)
            return self.cls(self.drop(torch.relu(f))), f

    return GRURecogniser


@dataclass
class Recogniser:
    net: Any
    spec: Any
    normalizer: Any
    classes: list[str]
    config: RecogniserConfig
    train_accuracy: float = float("nan")

    # -- inference --------------------------------------------------------
    def windows(self, motion: Motion) -> np.ndarray:
        from physaug.augment.cvae.representation import encode, sliding_windows

        return self.normalizer(sliding_windows(encode(motion, self.spec), self.spec.length)).astype(np.float32)

    def predict(self, motions: Sequence[Motion]) -> tuple[np.ndarray, np.ndarray]:
        """``(probabilities [N, C], features [N, D])``, each the mean over a motion's windows."""
        import torch

        self.net.eval()
        probs, feats = [], []
        with torch.no_grad():
            for m in motions:
                logits, f = self.net(torch.from_numpy(self.windows(m)))
                probs.append(torch.softmax(logits, -1).mean(0).numpy())
                feats.append(f.mean(0).numpy())
        C = len(self.classes)
        return (np.array(probs).reshape(-1, C), np.array(feats).reshape(len(motions), -1).astype(np.float64))

    def save(self, path: str | Path) -> None:
        import torch

        from physaug.io.atomic import atomic_write

        obj = {"net": self.net.state_dict(), "spec": self.spec.to_dict(), "normalizer": self.normalizer.to_dict(),
               "classes": self.classes, "config": asdict(self.config), "train_accuracy": self.train_accuracy,
               "n_features": self.spec.n_features}
        atomic_write(path, lambda p: torch.save(obj, p))

    @classmethod
    def load(cls, path: str | Path) -> "Recogniser":
        import torch

        from physaug.augment.cvae.representation import Normalizer, ReprSpec

        ck = torch.load(path, weights_only=False, map_location="cpu")
        cfg = RecogniserConfig(**ck["config"])
        net = _torch_modules()(ck["n_features"], len(ck["classes"]), cfg.hidden, cfg.layers, cfg.feature_dim,
                               cfg.dropout)
        net.load_state_dict(ck["net"])
        net.eval()
        return cls(net, ReprSpec.from_dict(ck["spec"]), Normalizer.from_dict(ck["normalizer"]), list(ck["classes"]),
                   cfg, float(ck.get("train_accuracy", float("nan"))))


def train_recogniser(motions: Sequence[Motion], labels: Sequence[str], classes: Sequence[str],
                     cfg: RecogniserConfig | None = None, *, progress: bool = True) -> Recogniser:
    """Train the GRU recogniser on real ``motions`` (random windows, ``crops_per_clip`` per clip per epoch)."""
    import torch
    from tqdm import tqdm

    from physaug.augment.cvae.representation import Normalizer, ReprSpec, crop_or_pad, encode

    cfg = cfg or RecogniserConfig()
    classes = list(classes)
    if not motions:
        raise ValidationError("train_recogniser: no motions")
    bad = sorted({l for l in labels if l not in classes})
    if bad:
        raise ValidationError(f"train_recogniser: labels {bad} not in classes {classes}")
    torch.set_num_threads(cfg.threads)
    torch.use_deterministic_algorithms(True)
    torch.manual_seed(cfg.seed)
    spec = ReprSpec.for_skeleton(motions[0].skeleton, cfg.fps, cfg.length)
    feats = [encode(m, spec) for m in motions]
    norm = Normalizer.fit(feats)
    y_clip = np.array([classes.index(l) for l in labels])
    net = _torch_modules()(spec.n_features, len(classes), cfg.hidden, cfg.layers, cfg.feature_dim, cfg.dropout)
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    # class-balanced loss: the classes have 11 to 26 training clips
    counts = np.bincount(y_clip, minlength=len(classes)).astype(np.float64)
    w = torch.tensor(counts.sum() / np.maximum(counts, 1) / len(classes), dtype=torch.float32)
    lossf = torch.nn.CrossEntropyLoss(weight=w)
    bar = tqdm(range(cfg.epochs), desc="recogniser", disable=not progress, unit="ep")
    for epoch in bar:
        rng = np.random.default_rng([cfg.seed, epoch])
        xs, ys = [], []
        for f, y in zip(feats, y_clip):
            for _ in range(cfg.crops_per_clip):
                xs.append(crop_or_pad(f, cfg.length, rng))
                ys.append(y)
        x = torch.from_numpy(norm(np.stack(xs)).astype(np.float32))
        y = torch.from_numpy(np.array(ys))
        perm = torch.from_numpy(rng.permutation(len(ys)))
        net.train()
        tot, correct = 0.0, 0
        for s in range(0, len(ys), cfg.batch_size):
            idx = perm[s:s + cfg.batch_size]
            logits, _ = net(x[idx])
            loss = lossf(logits, y[idx])
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            tot += float(loss.detach()) * len(idx)
            correct += int((logits.argmax(-1) == y[idx]).sum())
        bar.set_postfix(loss=f"{tot / len(ys):.3f}", acc=f"{correct / len(ys):.3f}")
    net.eval()
    rec = Recogniser(net, spec, norm, classes, cfg)
    p, _ = rec.predict(motions)
    rec.train_accuracy = float(np.mean(p.argmax(-1) == y_clip))
    return rec


# ---------------------------------------------------------------------------
# metrics
# ---------------------------------------------------------------------------
def accuracy(probs: np.ndarray, labels: Sequence[str], classes: Sequence[str]) -> float:
    y = np.array([list(classes).index(l) for l in labels])
    return float(np.mean(np.asarray(probs).argmax(-1) == y)) if len(y) else float("nan")


def confusion(probs: np.ndarray, labels: Sequence[str], classes: Sequence[str]) -> np.ndarray:
    """``[C, C]`` counts: row = intended class, column = recognised class."""
    C = len(classes)
    out = np.zeros((C, C), dtype=int)
    for p, l in zip(np.asarray(probs), labels):
        out[list(classes).index(l), int(np.argmax(p))] += 1
    return out


def frechet_distance(mu1: np.ndarray, sigma1: np.ndarray, mu2: np.ndarray, sigma2: np.ndarray) -> float:
    """``||mu1 - mu2||^2 + tr(S1 + S2 - 2 (S1 S2)^(1/2))`` (Heusel et al. 2017)."""
    from scipy import linalg

    mu1, mu2 = np.atleast_1d(mu1), np.atleast_1d(mu2)
    s1, s2 = np.atleast_2d(sigma1), np.atleast_2d(sigma2)
    diff = mu1 - mu2
    covmean = linalg.sqrtm(s1 @ s2)
    if not np.all(np.isfinite(covmean)):
        off = np.eye(s1.shape[0]) * 1e-6
        covmean = linalg.sqrtm((s1 + off) @ (s2 + off))
    covmean = np.real(covmean)
    return float(diff @ diff + np.trace(s1) + np.trace(s2) - 2.0 * np.trace(covmean))


def fid(features_a: np.ndarray, features_b: np.ndarray) -> float:
    """FID between two feature sets ``[N, D]`` (Gaussians fitted by sample mean and covariance)."""
    a, b = np.asarray(features_a, np.float64), np.asarray(features_b, np.float64)
    if len(a) < 2 or len(b) < 2:
        raise ValidationError(f"fid: need at least 2 samples per set, got {len(a)} and {len(b)}")
    return frechet_distance(a.mean(0), np.cov(a, rowvar=False), b.mean(0), np.cov(b, rowvar=False))


def fid_sampling_se(features: np.ndarray, reference: np.ndarray, labels: Sequence[str] | None = None, *,
                    n_boot: int = 200, seed: int = 0) -> float:
    """The FID's standard error from the sampling of ``features`` (the generated set): the standard deviation of
    ``fid(resample, reference)`` over ``n_boot`` bootstrap resamples of the set, drawn within each label where
    ``labels`` are given (the class mix stays as generated). The reference set is held fixed: it is shared by every
    set scored against it, so it moves their FIDs together.

    Two FIDs of sets that differ by less than about twice this are not told apart by the sampling alone. It tracks
    the spread between fresh draws of a few hundred motions (docs/cvae.md measures both); it underestimates that
    spread for very heavy-tailed features and overestimates it for small sets (tens of motions in tens of
    dimensions)."""
    import warnings

    from scipy import linalg

    a, b = np.asarray(features, np.float64), np.asarray(reference, np.float64)
    if len(a) < 2 or len(b) < 2:
        raise ValidationError(f"fid_sampling_se: need at least 2 samples per set, got {len(a)} and {len(b)}")
    if labels is not None and len(labels) != len(a):
        raise ValidationError(f"fid_sampling_se: {len(labels)} labels for {len(a)} feature rows")
    groups = [np.arange(len(a))] if labels is None else \
        [np.flatnonzero(np.asarray(labels) == c) for c in dict.fromkeys(labels)]
    rng = np.random.default_rng(seed)
    mu_b, s_b = b.mean(0), np.cov(b, rowvar=False)
    out = []
    with warnings.catch_warnings():  # a resample of a small set repeats rows: its covariance may be singular
        warnings.simplefilter("ignore", category=linalg.LinAlgWarning)
        for _ in range(n_boot):
            idx = np.concatenate([g[rng.integers(0, len(g), len(g))] for g in groups])
            x = a[idx]
            out.append(frechet_distance(x.mean(0), np.cov(x, rowvar=False), mu_b, s_b))
    return float(np.std(out, ddof=1))


def diversity(features: np.ndarray, n_pairs: int = 200, seed: int = 0) -> float:
    """Mean distance between ``n_pairs`` random pairs (two index sets drawn without
    replacement where there are enough motions; Action2Motion's ``S_d``)."""
    f = np.asarray(features, np.float64)
    rng = np.random.default_rng(seed)
    N = len(f)
    if N < 2:
        return float("nan")
    rep = n_pairs > N
    i = rng.choice(N, n_pairs, replace=rep)
    j = rng.choice(N, n_pairs, replace=rep)
    return float(np.linalg.norm(f[i] - f[j], axis=-1).mean())


def multimodality(features: np.ndarray, labels: Sequence[str], n_pairs: int = 20, seed: int = 0) -> float:
    """Per class, the mean distance of ``n_pairs`` random pairs within the class; mean over classes."""
    f = np.asarray(features, np.float64)
    labels = np.asarray(labels)
    rng = np.random.default_rng(seed)
    vals = []
    for c in sorted(set(labels.tolist())):
        idx = np.flatnonzero(labels == c)
        if len(idx) < 2:
            continue
        rep = n_pairs > len(idx)
        i = rng.choice(idx, n_pairs, replace=rep)
        j = rng.choice(idx, n_pairs, replace=rep)
        vals.append(np.linalg.norm(f[i] - f[j], axis=-1).mean())
    return float(np.mean(vals)) if vals else float("nan")


def evaluate_set(rec: Recogniser, motions: Sequence[Motion], labels: Sequence[str],
                 reference_features: np.ndarray, *, seed: int = 0, n_div: int = 200, n_mm: int = 20) -> dict[str, Any]:
    """Accuracy, FID (vs ``reference_features``), diversity, multimodality and the confusion matrix."""
    probs, feats = rec.predict(motions)
    return {"n": len(motions), "accuracy": accuracy(probs, labels, rec.classes),
            "fid": fid(feats, reference_features), "fid_se": fid_sampling_se(feats, reference_features, labels, seed=seed),
            "diversity": diversity(feats, n_div, seed),
            "multimodality": multimodality(feats, labels, n_mm, seed),
            "confusion": confusion(probs, labels, rec.classes).tolist(), "features": feats}


# ---------------------------------------------------------------------------
# generated sets on disk, and the whole evaluation
# ---------------------------------------------------------------------------
def read_manifest(folder: str | Path) -> list[tuple[Path, str]]:
    """``[(motion path, label)]`` of a generated set: ``folder/manifest.jsonl``
    (:mod:`physaug.io.manifest` rows with ``path`` and ``label``), else a
    ``manifest.tsv`` with ``path`` and ``label`` (or ``class``) columns; paths
    relative to the folder."""
    import csv

    from physaug.io.manifest import read_manifest as read_jsonl

    folder = Path(folder)
    jl, tsv = folder / "manifest.jsonl", folder / "manifest.tsv"
    if jl.is_file():
        raw = read_jsonl(jl)
    elif tsv.is_file():
        with open(tsv, newline="") as f:
            raw = list(csv.DictReader(f, delimiter="\t"))
    else:
        raise ValidationError(f"{folder}: no manifest.jsonl or manifest.tsv (write one with 'physaug augment-cvae')")
    rows = []
    for k, r in enumerate(raw, start=1):
        label = r.get("label", r.get("class"))
        if "path" not in r or label is None:
            raise ValidationError(f"{folder}: manifest row {k} lacks 'path' or 'label': {r}")
        p = Path(r["path"])
        rows.append((p if p.is_absolute() else folder / p, str(label)))
    return rows


def load_set(folder: str | Path, classes: Sequence[str] | None = None) -> tuple[list[Motion], list[str]]:
    """The motions and labels a manifest lists (only ``classes`` when given)."""
    from physaug.io import load_motion

    ms, ls = [], []
    for p, l in read_manifest(folder):
        if classes is not None and l not in classes:
            continue
        ms.append(load_motion(p))
        ls.append(l)
    return ms, ls


def evaluate_generation(data: str | Path, classes: Sequence[str], holdout: str,
                        sets: dict[str, tuple[Sequence[Motion], Sequence[str]]], *,
                        recogniser: Recogniser | str | Path | None = None, cfg: RecogniserConfig | None = None,
                        out: str | Path | None = None, seed: int = 0, progress: bool = True) -> dict[str, Any]:
    """The whole protocol: recogniser on real clips of every actor but ``holdout``; its accuracy on
    the held-out actor; for each named set accuracy, FID against the training actors' real clips
    (of the classes the set holds),
    diversity and multimodality, and ``fid_heldout``: FID against the held-out actor's real clips
    (ACTOR's FID_test). Real sets are scored the same way as references."""
    from physaug.io import load_motion
    from physaug.io.atomic import atomic_write_json
    from physaug.io.datasets import leave_one_actor_out, scan

    classes = list(classes)
    clips = scan(data, classes=classes)
    if not clips:
        raise ValidationError(f"{data}: no clips of classes {classes}")
    train_c, test_c = leave_one_actor_out(clips, holdout)
    train_m = [load_motion(c.path) for c in train_c]
    test_m = [load_motion(c.path) for c in test_c]
    train_l = [c.label for c in train_c]
    test_l = [c.label for c in test_c]
    rec = None
    if isinstance(recogniser, (str, Path)) and Path(recogniser).is_file():
        rec = Recogniser.load(recogniser)
        if rec.classes != classes:
            raise ValidationError(f"{recogniser}: recogniser classes {rec.classes} differ from {classes}")
        if cfg is not None and asdict(rec.config) != asdict(cfg):
            log.info("%s was trained with another config: training a new one", recogniser)
            rec = None
    if rec is not None:
        pass
    elif isinstance(recogniser, Recogniser):
        rec = recogniser
    else:
        rec = train_recogniser(train_m, train_l, classes, cfg, progress=progress)
        if isinstance(recogniser, (str, Path)):
            rec.save(recogniser)
    p_tr, f_tr = rec.predict(train_m)
    _, f_te = rec.predict(test_m) if test_m else (None, np.zeros((0, 1)))
    res: dict[str, Any] = {"classes": classes, "holdout": holdout, "n_train_clips": len(train_m),
                           "n_heldout_clips": len(test_m), "recogniser": asdict(rec.config)}
    all_sets = {"real_train": (train_m, train_l), "real_heldout": (test_m, test_l), **sets}
    for name, (ms, ls) in all_sets.items():
        if not len(ms):
            res[name] = {"n": 0}
            continue
        # FID against the real training-actor clips of the classes the set has
        present = set(ls)
        ref = f_tr[[l in present for l in train_l]]
        r = evaluate_set(rec, ms, ls, ref, seed=seed)
        # and against the held-out actor's real clips (ACTOR's FID_test)
        ref_te = f_te[[l in present for l in test_l]] if test_m else f_te
        r["fid_heldout"] = fid(r["features"], ref_te) if len(ref_te) >= 2 else float("nan")
        r["classes"] = [c for c in classes if c in present]
        r.pop("features")
        res[name] = r
    res["real_train"]["fid"] = res["real_train"]["fid_se"] = 0.0  # against itself
    if out is not None:
        atomic_write_json(Path(out) / "metrics.json", res)
    return res
