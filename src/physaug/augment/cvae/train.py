"""Training the CVAE: presets, data windows, the loop, checkpoints and resume.

Presets live in ``configs/cvae/*.toml`` (``paper``: Adam, lr 0.01, 6000 epochs,
unit loss weights; ``fast``: the CPU default). An *epoch* is one pass over
``crops_per_clip`` random windows of every training clip (crops are drawn from
``numpy.random.default_rng([seed, epoch])``, so a resumed run draws exactly the
windows an uninterrupted one would).

Outputs in ``out_dir``: ``checkpoint.pt`` (written atomically every
``checkpoint_every`` epochs and at the end; ``train`` resumes from it),
``model.pt`` (the final model for sampling), ``config.json`` (resolved config,
classes, data, versions), ``log.jsonl`` (losses per epoch), the reference skeleton's
ASF.
"""
from __future__ import annotations

import dataclasses
import json
import logging
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from physaug.errors import ValidationError

log = logging.getLogger("physaug.cvae")

CONFIG_DIR_CANDIDATES = ("configs/cvae",)
#: the generator's adversarial term: the GAN value's fake part log(1 - D) (the paper), its
#: non-saturating form -log D, or feature matching on the discriminators' last hidden layers
ADV_FORMS = ("minimax", "nonsaturating", "feature_matching")


@dataclass
class CVAEConfig:
    """Every setting of a training run (see configs/cvae/*.toml)."""

    preset: str = "fast"
    # representation
    fps: float = 30.0
    length: int = 96
    # model (the paper's sizes)
    latent: int = 128
    hidden: int = 256
    layers: int = 1
    discriminators: bool = True
    conditional_discriminators: bool = True
    #: how they read the class: "concat" (appended to the input) or "projection" (Miyato & Koyama 2018)
    discriminator_conditioning: str = "concat"
    # optimisation
    epochs: int = 150
    batch_size: int = 32
    crops_per_clip: int = 2
    lr: float = 1e-3
    lr_discriminator: float = 1e-3
    betas: tuple[float, float] = (0.9, 0.999)
    grad_clip: float = 1.0
    # loss weights: L = w_recon L_recon + w_prior L_prior + w_adv_seq L_adv^s + w_adv_frame L_adv^f
    w_recon: float = 1.0
    w_prior: float = 1.0
    w_adv_seq: float = 1.0
    w_adv_frame: float = 1.0
    adv_form: str = "minimax"
    #: weight gamma of the discriminators' R1 gradient penalty gamma/2 E||grad D(x_real)||^2 (0: none)
    r1_gamma: float = 0.0
    #: weight of matching-aware negatives (GAN-CLS, Reed et al. 2016): real windows paired with a wrong
    #: class count as fakes for the discriminators, so that they judge the class, not only realism (0: none)
    mismatch_weight: float = 0.0
    #: epochs trained as a plain CVAE before the discriminators join (0: from the start)
    adv_start_epoch: int = 0
    #: the discriminators' fakes: "both" (reconstructions and prior samples) or "prior" (prior samples only)
    adv_fakes: str = "both"
    #: decay of an exponential moving average of the encoder/decoder weights, updated after every
    #: step; model.pt then holds the average (0: none, the last weights)
    ema_decay: float = 0.0
    #: spectral normalisation of the discriminators' weight matrices (Miyato et al. 2018; on in the fast preset)
    spectral_norm: bool = False
    # bookkeeping
    seed: int = 0
    threads: int = 2
    checkpoint_every: int = 10
    reference_actor: str = "bd"
    extra: dict[str, Any] = field(default_factory=dict)

    def validate(self) -> "CVAEConfig":
        if self.adv_form not in ADV_FORMS:
            raise ValidationError(f"cvae config: adv_form must be one of {list(ADV_FORMS)}, got {self.adv_form!r}")
        for k in ("epochs", "batch_size", "crops_per_clip", "length", "latent", "hidden", "layers", "threads",
                  "checkpoint_every"):
            if int(getattr(self, k)) < 1:
                raise ValidationError(f"cvae config: {k} must be >= 1, got {getattr(self, k)}")
        if self.discriminator_conditioning not in ("concat", "projection"):
            raise ValidationError("cvae config: discriminator_conditioning must be 'concat' or 'projection', got "
                                  f"{self.discriminator_conditioning!r}")
        if self.adv_fakes not in ("both", "prior"):
            raise ValidationError(f"cvae config: adv_fakes must be 'both' or 'prior', got {self.adv_fakes!r}")
        if self.adv_start_epoch < 0:
            raise ValidationError(f"cvae config: adv_start_epoch must be >= 0, got {self.adv_start_epoch}")
        if self.r1_gamma < 0:
            raise ValidationError(f"cvae config: r1_gamma must be >= 0, got {self.r1_gamma}")
        if not 0.0 <= self.ema_decay < 1.0:
            raise ValidationError(f"cvae config: ema_decay must be in [0, 1), got {self.ema_decay}")
        if self.mismatch_weight < 0:
            raise ValidationError(f"cvae config: mismatch_weight must be >= 0, got {self.mismatch_weight}")
        if self.mismatch_weight > 0 and not self.conditional_discriminators:
            raise ValidationError("cvae config: mismatch_weight needs conditional_discriminators = true "
                                  "(a discriminator that does not see the class cannot tell a wrong one)")
        if self.lr <= 0 or self.lr_discriminator <= 0:
            raise ValidationError("cvae config: learning rates must be positive")
        self.betas = tuple(float(b) for b in self.betas)  # type: ignore[assignment]
        return self

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["betas"] = list(self.betas)
        return d


def find_config_dir() -> Path | None:
    """``configs/cvae`` of the source checkout (None when installed without it)."""
    here = Path(__file__).resolve()
    for parent in here.parents:
        c = parent / "configs" / "cvae"
        if c.is_dir():
            return c
    return None


def load_config(preset_or_path: str | os.PathLike = "fast", **overrides: Any) -> CVAEConfig:
    """A preset name (``paper``, ``fast``, ``tiny``) or a TOML file, then ``overrides`` (None ignored)."""
    from physaug.io.tomlfile import read_toml

    p = Path(preset_or_path)
    if not p.suffix:
        d = find_config_dir()
        if d is None or not (d / f"{p.name}.toml").is_file():
            avail = sorted(x.stem for x in d.glob("*.toml")) if d else []
            raise ValidationError(f"cvae preset {str(preset_or_path)!r} not found (available: {avail})")
        p = d / f"{p.name}.toml"
    raw = read_toml(p, "cvae config")
    known = {f.name for f in dataclasses.fields(CVAEConfig)}
    unknown = sorted(set(raw) - known)
    if unknown:
        raise ValidationError(f"{p}: unknown cvae config keys {unknown}")
    raw.setdefault("preset", p.stem)
    raw.update({k: v for k, v in overrides.items() if v is not None})
    return CVAEConfig(**raw).validate()


def versions() -> dict[str, str]:
    """Versions beside every output (one definition: :func:`physaug.io.manifest.versions`)."""
    from physaug.io.manifest import versions as _versions

    return _versions()


# ---------------------------------------------------------------------------
# data
# ---------------------------------------------------------------------------
@dataclass
class TrainingData:
    features: list[np.ndarray]  # per clip [T_i, F], raw (not normalised)
    labels: np.ndarray  # [N] class index
    actors: list[str | None]
    paths: list[str]


def load_training_data(clips: Sequence[Any], classes: Sequence[str], spec) -> TrainingData:
    """Read and encode clips (``physaug.io.datasets.Clip`` rows or paths with labels)."""
    from physaug.augment.cvae.representation import encode
    from physaug.io import load_motion

    feats, labels, actors, paths = [], [], [], []
    for c in clips:
        m = load_motion(c.path)
        if c.label not in classes:
            raise ValidationError(f"{c.path}: class {c.label!r} is not one of {list(classes)}")
        feats.append(encode(m, spec).astype(np.float32))
        labels.append(list(classes).index(c.label))
        actors.append(c.actor)
        paths.append(str(c.path))
    if not feats:
        raise ValidationError("cvae training: no clips")
    return TrainingData(feats, np.array(labels), actors, paths)


def epoch_windows(data: TrainingData, norm, length: int, crops: int, rng: np.random.Generator):
    """``(x [N, length, F] float32 normalised, y [N])`` shuffled, ``crops`` windows per clip."""
    from physaug.augment.cvae.representation import crop_or_pad

    xs, ys = [], []
    for f, y in zip(data.features, data.labels):
        for _ in range(crops):
            xs.append(crop_or_pad(f, length, rng))
            ys.append(y)
    x = norm(np.stack(xs)).astype(np.float32)
    y = np.array(ys)
    perm = rng.permutation(len(y))
    return x[perm], y[perm]


# ---------------------------------------------------------------------------
# the loop
# ---------------------------------------------------------------------------
def _save_atomic(obj: Any, path: Path) -> None:
    import torch

    from physaug.io.atomic import atomic_write

    atomic_write(path, lambda p: torch.save(obj, p))


def _set_determinism(cfg: CVAEConfig) -> None:
    import torch

    torch.set_num_threads(int(cfg.threads))
    torch.use_deterministic_algorithms(True)
    torch.manual_seed(cfg.seed)


def build(cfg: CVAEConfig, n_features: int, n_classes: int):
    import torch

    from physaug.augment.cvae.model import CVAE, Discriminators

    torch.manual_seed(cfg.seed)
    cvae = CVAE(n_features, n_classes, cfg.latent, cfg.hidden, cfg.layers)
    disc = (Discriminators(n_features, n_classes, cfg.hidden, cfg.conditional_discriminators,
                           cfg.discriminator_conditioning, cfg.spectral_norm) if cfg.discriminators else None)
    opt_g = torch.optim.Adam(cvae.parameters(), lr=cfg.lr, betas=tuple(cfg.betas))
    opt_d = torch.optim.Adam(disc.parameters(), lr=cfg.lr_discriminator, betas=tuple(cfg.betas)) if disc else None
    return cvae, disc, opt_g, opt_d


def ema_update(ema: dict, state: dict, decay: float) -> None:
    """``ema <- decay * ema + (1 - decay) * state`` for every floating tensor (others copied), in place."""
    import torch

    with torch.no_grad():
        for k, v in state.items():
            if v.dtype.is_floating_point:
                ema[k].mul_(decay).add_(v, alpha=1.0 - decay)
            else:
                ema[k].copy_(v)


def train_step(cvae, disc, opt_g, opt_d, x, y, cfg: CVAEConfig, gen) -> dict[str, float]:
    """One update of the discriminators (if any) then of the encoder/decoder."""
    import torch

    from physaug.augment.cvae import model as M

    T, Fdim = x.shape[1], x.shape[2]
    c = cvae.one_hot(y)
    x_hat, mu, logvar = cvae(x, y, generator=gen)
    z = torch.randn(mu.shape, generator=gen)
    x_prior = cvae.decoder(z, c, T)
    out: dict[str, float] = {}
    prior_only = cfg.adv_fakes == "prior"
    if disc is not None:
        fake = (x_prior if prior_only else torch.cat([x_hat, x_prior])).detach()
        cc = c if prior_only else torch.cat([c, c])
        d_loss_s = M.discriminator_loss(disc.seq(x, c), disc.seq(fake, cc))
        d_loss_f = M.discriminator_loss(disc.frame(x, c), disc.frame(fake, cc))
        d_total = d_loss_s + d_loss_f
        if cfg.mismatch_weight > 0 and cvae.n_classes > 1:
            # every real window with another class (a random non-zero shift of its label) is a fake
            shift = torch.randint(1, cvae.n_classes, y.shape, generator=gen)
            cw = cvae.one_hot((y.long() + shift) % cvae.n_classes)
            mm = M.mismatch_loss(disc.seq(x, cw)) + M.mismatch_loss(disc.frame(x, cw))
            d_total = d_total + cfg.mismatch_weight * mm
            out["d_mismatch"] = float(mm.detach())
        if cfg.r1_gamma > 0:
            r1 = M.r1_penalty(disc.seq, x, c) + M.r1_penalty(disc.frame, x, c)
            d_total = d_total + 0.5 * cfg.r1_gamma * r1
            out["r1"] = float(r1.detach())
        opt_d.zero_grad(set_to_none=True)
        d_total.backward()
        torch.nn.utils.clip_grad_norm_(disc.parameters(), cfg.grad_clip)
        opt_d.step()
        out["d_seq"] = float(d_loss_s.detach())
        out["d_frame"] = float(d_loss_f.detach())
    l_rec = M.recon_loss(x, x_hat)
    l_pri = M.prior_loss(mu, logvar, T * Fdim)
    loss = cfg.w_recon * l_rec + cfg.w_prior * l_pri
    out["recon"] = float(l_rec.detach())
    out["prior"] = float(l_pri.detach())
    out["kl"] = float(M.kl_divergence(mu, logvar).mean().detach())
    if disc is not None:
        fake = x_prior if prior_only else torch.cat([x_hat, x_prior])
        cc = c if prior_only else torch.cat([c, c])
        for p in disc.parameters():
            p.requires_grad_(False)
        if cfg.adv_form == "feature_matching":
            # real and fake batches hold the same classes (prior samples use the real batch's labels)
            with torch.no_grad():
                fs_real, ff_real = disc.seq.features(x, c), disc.frame.features(x, c)
            ff_fake = disc.frame.features(fake, cc)
            if not prior_only:  # reconstructions and prior samples: each against the real batch
                fs_fake = disc.seq.features(fake, cc)
                a_s = sum(M.feature_matching_loss(fs_real, h) for h in fs_fake.chunk(2))
                a_f = sum(M.feature_matching_loss(ff_real, h) for h in ff_fake.chunk(2))
            else:
                a_s = M.feature_matching_loss(fs_real, disc.seq.features(fake, cc))
                a_f = M.feature_matching_loss(ff_real, ff_fake)
        else:
            a_s = M.generator_adv_loss(disc.seq(fake, cc), cfg.adv_form)
            a_f = M.generator_adv_loss(disc.frame(fake, cc), cfg.adv_form)
        for p in disc.parameters():
            p.requires_grad_(True)
        loss = loss + cfg.w_adv_seq * a_s + cfg.w_adv_frame * a_f
        out["adv_seq"] = float(a_s.detach())
        out["adv_frame"] = float(a_f.detach())
    opt_g.zero_grad(set_to_none=True)
    loss.backward()
    torch.nn.utils.clip_grad_norm_(cvae.parameters(), cfg.grad_clip)
    opt_g.step()
    out["loss"] = float(loss.detach())
    return out


_DISCRIMINATOR_ONLY = ("lr_discriminator", "w_adv_seq", "w_adv_frame", "adv_form", "conditional_discriminators",
                       "adv_start_epoch", "adv_fakes", "discriminator_conditioning", "r1_gamma",
                       "mismatch_weight", "spectral_norm")


def _comparable(cfg: dict[str, Any]) -> dict[str, Any]:
    """The config fields a checkpoint must share to be resumed: all but ``epochs`` (which may
    grow) and ``preset`` (a name, not a setting), and without discriminators none of the
    discriminators' settings."""
    cfg = {**CVAEConfig().to_dict(), **cfg}  # a setting added since the checkpoint: its default then
    drop = {"epochs", "preset"} | (set(_DISCRIMINATOR_ONLY) if not cfg.get("discriminators", True) else set())
    return {k: v for k, v in cfg.items() if k not in drop}


def train(clips: Sequence[Any], classes: Sequence[str], cfg: CVAEConfig, out_dir: str | os.PathLike, *,
          resume: bool = True, progress: bool = True, stop_after_epochs: int | None = None) -> Path:
    """Train on ``clips`` (dataset rows with ``path``, ``label``, ``actor``); returns ``model.pt``.

    With ``resume`` a ``checkpoint.pt`` in ``out_dir`` is continued (its config must
    match, except that ``epochs`` may be raised to train on). ``stop_after_epochs`` ends this call early (as if killed) after so many
    epochs of this call; the next call resumes."""
    import torch
    from tqdm import tqdm

    from physaug.augment.cvae.representation import Normalizer, ReprSpec
    from physaug.io import load_motion
    from physaug.io.atomic import atomic_write_json, atomic_write_text

    cfg.validate()
    classes = list(classes)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    _set_determinism(cfg)
    ref_clip = next((c for c in clips if c.actor == cfg.reference_actor), clips[0] if clips else None)
    if ref_clip is None:
        raise ValidationError("cvae training: no clips")
    ref = load_motion(ref_clip.path)
    spec = ReprSpec.for_skeleton(ref.skeleton, cfg.fps, cfg.length)
    data = load_training_data(clips, classes, spec)
    norm = Normalizer.fit(data.features)
    ref_asf_src = ref.skeleton.meta.get("source")
    ref_asf = out / f"reference_{ref_clip.actor or 'skeleton'}.asf"
    if ref_asf_src and Path(ref_asf_src).is_file():
        atomic_write_text(ref_asf, Path(ref_asf_src).read_text(encoding="latin-1"))
    else:
        from physaug.io import save_asf

        save_asf(ref.skeleton, ref_asf)
    info = {"config": cfg.to_dict(), "classes": classes, "spec": spec.to_dict(), "n_clips": len(data.labels),
            "clips_per_class": {k: int(np.sum(data.labels == i)) for i, k in enumerate(classes)},
            "actors": sorted({a for a in data.actors if a}), "reference_skeleton": ref_asf.name,
            "reference_actor": ref_clip.actor, "versions": versions()}
    atomic_write_json(out / "config.json", info)

    cvae, disc, opt_g, opt_d = build(cfg, spec.n_features, len(classes))
    ema = {k: v.detach().clone() for k, v in cvae.state_dict().items()} if cfg.ema_decay else None
    start_epoch, seconds = 0, 0.0
    ckpt_path = out / "checkpoint.pt"
    log_path = out / "log.jsonl"
    if resume and ckpt_path.is_file():
        ck = torch.load(ckpt_path, weights_only=False)
        same = _comparable(ck["config"]) == _comparable(cfg.to_dict())
        if not same or ck["classes"] != classes or int(ck["epoch"]) > cfg.epochs:
            raise ValidationError(f"{ckpt_path}: checkpoint was trained with another config or classes (or past "
                                  f"{cfg.epochs} epochs); use a new --out or --no-resume (only 'epochs' may grow)")
        cvae.load_state_dict(ck["cvae"])
        opt_g.load_state_dict(ck["opt_g"])
        if ema is not None:
            ema = {k: v.clone() for k, v in ck["ema"].items()}
        if disc is not None:
            disc.load_state_dict(ck["disc"])
            opt_d.load_state_dict(ck["opt_d"])
        start_epoch, seconds = int(ck["epoch"]), float(ck["seconds"])
        log.info("resuming %s at epoch %d", ckpt_path, start_epoch)
        # keep the log consistent with the checkpoint
        if log_path.is_file():
            rows = [r for r in log_path.read_text().splitlines() if r and json.loads(r)["epoch"] < start_epoch]
            atomic_write_text(log_path, "".join(r + "\n" for r in rows))
    elif log_path.is_file():
        log_path.unlink()

    def bundle(epoch: int) -> dict[str, Any]:
        return {"config": cfg.to_dict(), "classes": classes, "spec": spec.to_dict(), "normalizer": norm.to_dict(),
                "cvae": cvae.state_dict(), "disc": disc.state_dict() if disc is not None else None,
                "opt_g": opt_g.state_dict(), "opt_d": opt_d.state_dict() if opt_d is not None else None,
                "ema": ema, "epoch": epoch, "seconds": seconds, "reference_asf": ref_asf.read_text(encoding="latin-1"),
                "reference_asf_name": ref_asf.name, "versions": versions(),
                "source_format": Path(ref_clip.path).suffix.lstrip(".").lower() or "npz", "source_fps": ref.fps,
                "model_args": {"n_features": spec.n_features, "n_classes": len(classes), "latent": cfg.latent,
                               "hidden": cfg.hidden, "layers": cfg.layers}}

    bar = tqdm(range(start_epoch, cfg.epochs), initial=start_epoch, total=cfg.epochs, desc="train-cvae",
               disable=not progress, unit="ep")
    done_here = 0
    for epoch in bar:
        t0 = time.perf_counter()
        rng = np.random.default_rng([cfg.seed, epoch])
        gen = torch.Generator().manual_seed(int(cfg.seed) * 1_000_003 + epoch)
        x_all, y_all = epoch_windows(data, norm, cfg.length, cfg.crops_per_clip, rng)
        sums: dict[str, float] = {}
        nb = 0
        cvae.train()
        for s in range(0, len(y_all), cfg.batch_size):
            x = torch.from_numpy(x_all[s:s + cfg.batch_size])
            y = torch.from_numpy(y_all[s:s + cfg.batch_size])
            r = train_step(cvae, disc if epoch >= cfg.adv_start_epoch else None, opt_g, opt_d, x, y, cfg, gen)
            if ema is not None:
                ema_update(ema, cvae.state_dict(), cfg.ema_decay)
            for k, v in r.items():
                sums[k] = sums.get(k, 0.0) + v
            nb += 1
        seconds += time.perf_counter() - t0
        row = {"epoch": epoch, **{k: v / nb for k, v in sums.items()}, "seconds": round(seconds, 2)}
        with open(log_path, "a") as f:
            f.write(json.dumps(row) + "\n")
        bar.set_postfix(recon=f"{row['recon']:.3f}", kl=f"{row['kl']:.1f}",
                        **({"d_s": f"{row['d_seq']:.2f}", "d_f": f"{row['d_frame']:.2f}"} if "d_seq" in row else {}))
        done_here += 1
        last = epoch + 1 == cfg.epochs
        if (epoch + 1) % cfg.checkpoint_every == 0 or last or (stop_after_epochs and done_here >= stop_after_epochs):
            _save_atomic(bundle(epoch + 1), ckpt_path)
        if stop_after_epochs and done_here >= stop_after_epochs and not last:
            bar.close()
            return ckpt_path
    bar.close()
    final = bundle(cfg.epochs)
    for k in ("opt_g", "opt_d", "ema"):
        final.pop(k)
    if ema is not None:  # sample from the averaged weights
        final["cvae"] = ema
    model_path = out / "model.pt"
    _save_atomic(final, model_path)
    info["train_seconds"] = round(seconds, 2)
    info["epochs_done"] = cfg.epochs
    atomic_write_json(out / "config.json", info)
    return model_path
